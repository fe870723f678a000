from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.dynamics import ArmModel
from controller.world.config import DEFAULT_PHANTOM_SPEC


@pytest.fixture(scope="session")
def arm_model() -> ArmModel:
    return ArmModel()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20260601)


def random_configuration(model: ArmModel, rng: np.random.Generator) -> np.ndarray:
    """A configuration well inside the joint limits (the ±2π wrist limits are narrowed to ±π)."""
    lower = np.maximum(model.q_lower_rad, -np.pi) + 0.1
    upper = np.minimum(model.q_upper_rad, np.pi) - 0.1
    return rng.uniform(lower, upper)


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default right-thoracic 30° phantom (the demo's patient), built once."""
    from models.phantom import build_phantom, load_spec

    folder = tmp_path_factory.mktemp("phantom") / "right-thoracic-30"
    build_phantom(load_spec(DEFAULT_PHANTOM_SPEC)).save(folder)
    return folder


@pytest.fixture(scope="session")
def still_phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default phantom, not breathing (``"breathing": null``): for tests of mechanics that a moving patient
    would blur, e.g. a probe holding its position after a sensor fault (a 2.8 mm breath on a 5.1 kN/m back is
    ±7 N at a held probe)."""
    import json

    from models.phantom import build_phantom, parse_spec

    folder = tmp_path_factory.mktemp("phantom") / "right-thoracic-30-still"
    spec = {**json.loads(Path(DEFAULT_PHANTOM_SPEC).read_text()), "breathing": None}
    build_phantom(parse_spec(spec)).save(folder)
    return folder
