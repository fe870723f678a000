import numpy as np
import pytest

from models.phantom import Phantom
from models.reconstruction.frames import FrameBatch, FrameDetection, TrackedFrame
from models.reconstruction.simulate import SweepConfig, simulate_sweep


@pytest.fixture(scope="session")
def partial_sweep(phantom: Phantom) -> FrameBatch:
    """T6–T9 (y 200–270 mm) at 0.5 mm steps, half-resolution rendering: a short stretch with real anatomy."""
    return simulate_sweep(phantom, SweepConfig(step_mm=0.5, start_mm=200.0, stop_mm=270.0, render_scale=0.5))


def identity_pose(x_mm: float = 0.0, y_mm: float = 0.0, z_mm: float = 0.0) -> np.ndarray:
    """A probe looking straight down into the back (probe z = -P z), aperture along -P x, elevation along P y."""
    T = np.eye(4)
    T[:3, :3] = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = np.array([x_mm, y_mm, z_mm]) / 1000.0
    return T


def frame(
    image: np.ndarray, T: np.ndarray, time_s: float = 0.0, detection: FrameDetection | None = None
) -> TrackedFrame:
    return TrackedFrame(image, T, time_s, 10.0, detection)
