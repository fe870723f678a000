"""One full T1–L5 scan at the real sampling: 3 mm/s at 10 frames/s (0.3 mm between frames), full resolution."""

from pathlib import Path

import numpy as np
import pytest

from models.curvature.evaluation import EVALUATION_SET, curve_errors
from models.curvature.imaging import analyse_directory
from models.phantom import build_phantom
from models.reconstruction.simulate import SweepConfig, iter_sweep
from models.reconstruction.store import FramesWriter


@pytest.mark.slow
def test_a_full_scan_written_like_the_worker_does_gives_the_angles(tmp_path: Path) -> None:
    phantom = build_phantom(EVALUATION_SET[0])  # right thoracic 30°, T5–T12
    with FramesWriter(tmp_path / "frames", fsync=False, background=True) as writer:
        for frame in iter_sweep(phantom, SweepConfig(step_mm=0.3, margin_mm=10.0)):
            writer.append(frame)
    outcome = analyse_directory(tmp_path / "frames", tmp_path / "out")
    assert len(outcome.reconstruction.tracking) > 1200
    result = outcome.curvature
    assert result.levels_identified
    (error,) = curve_errors(phantom, result)
    assert error.measured is not None and error.measured.levels == ["T5", "T12"]
    assert abs(error.spa_error_deg) <= 3.0 and abs(error.cobb_error_deg) <= 4.0
    # the coronal image shows the curve: the spinous line swings ~30 mm to the right and back
    line = result.line
    assert np.ptp(line.x_mm[line.support > 0.05]) > 25.0
    assert (tmp_path / "out" / "coronal.png").exists()
