"""The coverage map: bins with good detections, the gaps and the levels they touch, missing levels."""

from __future__ import annotations

import numpy as np

from models.curvature.coverage import coverage_map
from models.reconstruction.frames import FrameBatch


def _sweep(y_mm: np.ndarray, good: np.ndarray) -> FrameBatch:
    n = len(y_mm)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 1, 3] = y_mm / 1000.0
    f32 = np.zeros(n, np.float32)
    return FrameBatch(
        images=np.zeros((n, 0, 0), np.uint8),
        T_patient_probe=poses,
        time_s=np.arange(n) * 0.1,
        force_n=f32.astype(float),
        det_ran=np.ones(n, bool),
        det_present=good.copy(),
        det_confidence=np.where(good, 0.9, 0.1).astype(np.float32),
        det_x_px=f32,
        det_y_px=f32,
        det_lateral_mm=f32,
    )


def test_a_stretch_without_detections_is_a_gap_with_its_levels() -> None:
    y = np.arange(0.0, 200.0, 0.3)
    good = ~((y >= 80.0) & (y < 105.0))  # 25 mm lost (e.g. the probe lifted over a rib hump)
    tips = np.arange(10.0, 200.0, 25.0)  # 8 tips, caudal first
    names = ["L5", "L4", "L3", "L2", "L1", "T12", "T11", "T10"]
    cov = coverage_map(_sweep(y, good), tips, names, planned_levels=["T9", *names[::-1]])
    assert len(cov.gaps) == 1
    gap = cov.gaps[0]
    assert 75.0 <= gap.from_mm <= 80.0 and 105.0 <= gap.to_mm <= 110.0
    assert set(gap.levels) == {"L2", "L1"}  # the tips at 85 and 110: their levels span 72.5–122.5 mm
    assert cov.per_level["L2"] < 0.5 and cov.per_level["L5"] == 1.0
    assert cov.missing_levels == ("T9",)
    assert cov.to_json()["covered"].count("0") == 5


def test_a_complete_sweep_has_no_gap_and_short_dropouts_do_not_count() -> None:
    y = np.arange(0.0, 100.0, 0.3)
    good = np.ones(len(y), bool)
    good[::7] = False  # scattered misses
    good[(y > 50) & (y < 53)] = False  # a 3 mm dropout
    cov = coverage_map(_sweep(y, good))
    assert cov.gaps == () and 0.9 <= cov.share < 1.0  # one 5 mm bin short, no 10 mm gap


def _lumbar_sweep(missed_tip: int | None = None) -> tuple[FrameBatch, np.ndarray, list[str]]:
    """A lumbar sweep at a 35 mm pitch: each process detected over 22 mm, none over the 13 mm between two (the
    interspinous space, as the hard world's population scans show it); ``missed_tip``: one process never detected."""
    tips = np.arange(20.0, 200.0, 35.0)
    y = np.arange(0.0, 200.0, 0.3)
    good = np.zeros(len(y), bool)
    for k, tip in enumerate(tips):
        if k != missed_tip:
            good |= np.abs(y - tip) <= 11.0
    found = [k for k in range(len(tips)) if k != missed_tip]
    names = ["L5", "L4", "L3", "L2", "L1", "T12"]
    return _sweep(y, good), tips[found], [names[k] for k in found]


def test_the_space_between_two_processes_is_not_a_gap() -> None:
    sweep, tips, names = _lumbar_sweep()
    cov = coverage_map(sweep, tips, names)
    assert cov.gaps == () and cov.to_json()["covered"].count("0") >= 8  # bins without a process, yet no gap


def test_a_process_that_was_never_detected_is_a_gap() -> None:
    sweep, tips, names = _lumbar_sweep(missed_tip=2)
    cov = coverage_map(sweep, tips, names)
    assert len(cov.gaps) == 1
    gap = cov.gaps[0]
    assert gap.from_mm <= 90.0 - 11.0 and gap.to_mm >= 90.0 + 11.0  # around L3's process at 90 mm
