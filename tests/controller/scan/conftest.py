from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from controller.world.config import DEFAULT_PHANTOM_SPEC

PartsFactory = Callable[..., Any]


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default right-thoracic 30° phantom, built once."""
    from models.phantom import build_phantom, load_spec

    folder = tmp_path_factory.mktemp("phantom") / "right-thoracic-30"
    build_phantom(load_spec(DEFAULT_PHANTOM_SPEC)).save(folder)
    return folder


def sim_parts(phantom_dir: Path, *, start_level: str = "L3", rendering: str = "inline", **world: Any) -> Any:
    """The simulated set-up's parts with the phantom on the table; short test sweeps start at L3 (a lumbar stretch
    where every frame shows a spinous process)."""
    from controller.world import TechnicianConfig, WorldConfig
    from controller.world.parts import sim_scan_parts
    from controller.world.sim_world import SimWorld

    config = WorldConfig(
        phantom_dir=phantom_dir, rendering=rendering, technician=TechnicianConfig(start_level=start_level), **world
    )  # type: ignore[arg-type]
    return sim_scan_parts(SimWorld(config))
