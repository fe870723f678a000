from __future__ import annotations

import numpy as np
import pytest

from controller.dynamics import ArmModel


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
