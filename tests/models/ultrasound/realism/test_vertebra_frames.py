"""The pymust reference frames of a vertebra (``vertebra_frames.npz``) and the shipped detector on them.

Issue 13 (b): the detector finds the spinous process within 4 mm on >= 90 % of the pymust reference frames.
"""

from __future__ import annotations

import numpy as np
import pytest

from models.detector import SpinousProcessDetector
from models.detector.evaluate import evaluate
from models.ultrasound.realism.make_vertebra_frames import (
    FRAMES_PATH,
    N_FRAMES,
    example_simulator,
    make_frame,
    plane_reflector_gain,
    reference_poses,
)
from models.ultrasound.realism.vertebra_frames import StoredFrames, frame_set, load_frames


@pytest.fixture(scope="module")
def stored() -> StoredFrames:
    return load_frames()


def test_ten_small_frames_with_their_truth(stored: StoredFrames) -> None:
    assert FRAMES_PATH.stat().st_size < 3_000_000  # 2.5 MB: speckle does not compress (lzma gains 6 %)
    assert stored.images.shape == (N_FRAMES, 480, 640) and stored.images.dtype == np.uint8
    assert len(set(stored.level.tolist())) >= N_FRAMES - 1  # nine different processes (two poses cut T7)
    assert np.all(stored.half_width_mm >= 1.0) and np.all(stored.visible)
    assert stored.T_patient_probe.shape == (N_FRAMES, 4, 4)


@pytest.mark.xfail(
    strict=True,
    reason="measured 0/10 within 4 mm (0 detected) for v1 and for v2_physics: on the pymust frames the cap is as "
    "bright as the model's but its shadow is filled in to within 2.5 dB of the speckle (one plane wave, no transmit "
    "focus), so both detectors say absent; the goal is not met (docs/models/README.md)",
)
def test_shipped_detector_within_4mm_on_90_percent(stored: StoredFrames) -> None:
    result = evaluate(SpinousProcessDetector.load_default(1), frame_set(stored))
    print(result.to_json())
    assert result.present_frames == N_FRAMES
    assert result.within_4mm_fraction >= 0.9


@pytest.mark.slow
def test_stored_frame_is_what_the_script_makes(stored: StoredFrames) -> None:
    """Regenerate frame 0 with pymust (142 s at load ≈ 8, up to 9 min when loaded): the stored frames are pymust's
    output (mean |difference| ≤ 0.5 grey level, 99 % of pixels within 2)."""
    sim = example_simulator()
    pose = reference_poses(sim, n=1)[0]
    assert np.allclose(pose.T_patient_probe, stored.T_patient_probe[0])
    fresh = make_frame(sim, pose, plane_reflector_gain()).image.astype(int)
    diff = np.abs(fresh - stored.images[0].astype(int))
    assert diff.mean() <= 0.5 and np.percentile(diff, 99) <= 2
