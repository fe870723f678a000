import numpy as np
import pytest

from models.curvature.spinous import SpinousConfig, chord_tilts_deg, find_tips, fit_line, spinous_points
from models.phantom.truth import spinous_line_tilts_deg
from models.reconstruction.frames import FrameBatch
from models.reconstruction.simulate import SweepConfig, simulate_sweep
from models.ultrasound.geometry import ProbeGeometry
from tests.models.curvature.conftest import Evaluated


def test_chord_tilts_follow_the_truth_definition(evaluated: list[Evaluated]) -> None:
    phantom = evaluated[0].phantom
    tips = np.array([lv.sp_tip_mm for lv in phantom.truth.levels])  # cranial → caudal
    expected = spinous_line_tilts_deg(list(tips))[::-1]
    np.testing.assert_allclose(chord_tilts_deg(tips[::-1, :2]), expected, atol=1e-9)


def test_the_line_fit_weighs_out_false_detections() -> None:
    rng = np.random.default_rng(0)
    y = np.linspace(0.0, 200.0, 400)
    x = 0.1 * y + rng.normal(0.0, 0.8, y.size)
    false = rng.choice(y.size, 20, replace=False)
    x[false] += rng.choice([-1.0, 1.0], 20) * rng.uniform(10.0, 30.0, 20)
    from models.curvature.spinous import SpinousPoints

    points = SpinousPoints(
        np.column_stack([x, y, np.zeros_like(y)]), np.zeros_like(y), y, np.arange(y.size), np.ones_like(y)
    )
    line = fit_line(points, SpinousConfig())
    assert np.all(line.point_weight[false] < 0.5)
    inner = (line.y_mm > 20) & (line.y_mm < 180)
    np.testing.assert_allclose(line.slope[inner], 0.1, atol=0.03)
    assert line.tilt_at(100.0) == pytest.approx(-np.degrees(np.arctan(0.1)), abs=1.5)


def test_tips_are_found_where_the_processes_end(evaluated: list[Evaluated]) -> None:
    item = evaluated[0]  # right thoracic 30°, 20 mm of tissue
    true = np.array([lv.sp_tip_mm[:2] for lv in item.phantom.truth.levels])[::-1]
    tips = item.result.tips
    assert len(tips) == len(true)
    np.testing.assert_allclose(tips.xy_mm[:, 0], true[:, 0], atol=2.0)
    np.testing.assert_allclose(tips.xy_mm[:, 1], true[:, 1], atol=6.0)  # the plateau's middle, within a tip's height
    thoracic_shafts = np.isfinite(tips.shaft[5:, 1])  # T12 … T1: inclined processes show a shaft
    assert thoracic_shafts.mean() > 0.7 and np.all(tips.shaft[thoracic_shafts.nonzero()[0] + 5, 1] < 0)


def test_missed_and_false_detections_do_not_add_or_lose_tips(evaluated: list[Evaluated]) -> None:
    item = evaluated[3]  # 10 mm of tissue: the clearest images
    tracking: FrameBatch = item.reconstruction.tracking
    g = ProbeGeometry()
    rng = np.random.default_rng(1)
    cut = tracking.det_present & (rng.random(len(tracking)) < 0.1)  # another 10 % missed
    spoiled = FrameBatch(
        tracking.images,
        tracking.T_patient_probe,
        tracking.time_s,
        tracking.force_n,
        tracking.det_ran,
        tracking.det_present & ~cut,
        tracking.det_confidence,
        tracking.det_x_px,
        tracking.det_y_px,
        tracking.det_lateral_mm,
    )
    cfg = SpinousConfig()
    points = spinous_points(spoiled, g, cfg)
    assert len(find_tips(points, fit_line(points, cfg), cfg)) == 17


def test_a_frame_rate_change_does_not_change_the_tips(evaluated: list[Evaluated]) -> None:
    item = evaluated[0]
    denser = simulate_sweep(item.phantom, SweepConfig(step_mm=0.5, render_scale=0.5, start_mm=150.0, stop_mm=260.0))
    cfg = SpinousConfig()
    points = spinous_points(denser, ProbeGeometry(), cfg)
    tips = find_tips(points, fit_line(points, cfg), cfg)
    reduced = item.result.tips.xy_mm
    inside = reduced[(reduced[:, 1] > 160.0) & (reduced[:, 1] < 250.0)]
    assert len(inside) >= 3
    for xy in inside:
        assert np.min(np.linalg.norm(tips.xy_mm - xy, axis=1)) < 4.0


def test_two_lumbar_crests_with_no_gap_between_them_are_two_processes() -> None:
    """L4 and L3 close together: the trace never breaks, it only sinks 4 mm between the two tips and rises again."""
    from models.curvature.spinous import SpinousPoints, Tips

    y = np.arange(5.0, 50.0, 0.3)
    config = SpinousConfig()

    def tips_of(depth: np.ndarray) -> Tips:
        trace = np.column_stack([np.zeros_like(y), y, -depth])
        points = SpinousPoints(trace, depth, y, np.arange(y.size), np.ones_like(y))
        return find_tips(points, fit_line(points, config), config)

    # crests at 15 and 40 mm, the valley at 27.5
    np.testing.assert_allclose(
        tips_of(25.0 + 4.0 * np.sin(np.pi * (y - 15.0) / 25.0) ** 2).xy_mm[:, 1], [15, 40], atol=1.5
    )
    # a shallower dip (breathing, the probe's own ride over the skin) does not split a process
    assert len(tips_of(25.0 + 1.0 * np.sin(np.pi * (y - 15.0) / 25.0) ** 2)) == 1
    # nor does a bump on a thoracic shaft on its way down, 10 mm deeper than the tip it leaves
    shaft = np.interp(y, [5.0, 15.0, 25.0, 30.0, 50.0], [21.0, 20.0, 33.5, 30.8, 46.8])
    assert len(tips_of(shaft)) == 1
