from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.guidance import LateralConfig, LateralGuidance, SurfaceModel, SweepProfile


def test_track_follows_a_sloped_spine_and_anticipates_it() -> None:
    guidance = LateralGuidance(0.0, 0.0)
    for k in range(1, 200):
        y = 0.3 * k  # 3 mm/s at 10 Hz
        guidance.update(y, 0.25 * y, 0.9)  # the process drifts 0.25 mm per mm cranially
    assert guidance.predict(60.0) == pytest.approx(15.0, abs=0.3)
    assert guidance.slope == pytest.approx(0.25, abs=0.02)


def test_detections_while_the_probe_stands_do_not_tilt_the_track() -> None:
    guidance = LateralGuidance(0.0, 0.0)
    for k in range(30):  # pressing on at the start mark: y creeps by 0.1 µm a frame, the image shifts by millimetres
        guidance.update(1e-4 * k, 1.5 * (-1) ** k, 0.9)
    assert abs(guidance.slope) < 0.01
    assert abs(guidance.predict(20.0)) < 1.0  # 20 mm on, the track has not wandered off


def test_false_detection_far_from_the_track_is_rejected() -> None:
    guidance = LateralGuidance(0.0, 0.0)
    for k in range(1, 30):
        guidance.update(0.3 * k, 0.0, 0.9)
    estimate = guidance.update(9.3, 25.0, 0.95)  # a bright rib 25 mm aside
    assert not estimate.accepted and guidance.x_mm == pytest.approx(0.0, abs=1e-6)
    low = guidance.update(9.6, 1.0, 0.2)  # below the confidence threshold
    assert not low.accepted and low.consecutive_misses == 2


def test_misses_coast_on_the_slope_and_the_gate_widens_to_reacquire() -> None:
    config = LateralConfig(reacquire_after_misses=3)
    guidance = LateralGuidance(0.0, 0.0, config)
    for k in range(1, 100):
        guidance.update(0.3 * k, 0.1 * 0.3 * k, 0.9)
    x_before, y_before = guidance.x_mm, guidance.y_mm
    for k in range(3):
        guidance.update(y_before + 0.3 * (k + 1), None, 0.0)
    assert guidance.x_mm == pytest.approx(x_before + 0.1 * 0.9, abs=0.05)
    # After 3 misses a measurement 12 mm off (beyond the 8 mm gate, within twice it) is taken.
    assert guidance.update(guidance.y_mm + 0.3, guidance.predict(guidance.y_mm + 0.3) + 12.0, 0.9).accepted


def test_before_any_track_is_held_the_gate_stays_narrow_whatever_the_misses() -> None:
    """At the sweep's start the prior is the technician's mark: a confident detection 14 mm beside it (a deep
    image's false structure, which stays 14 mm from the probe wherever it goes) is refused however long the probe
    stood pressing without a detection; the spine's own, near the mark, is taken."""
    config = LateralConfig(reacquire_after_misses=3)
    guidance = LateralGuidance(0.0, 0.0, config)
    for _ in range(20):
        guidance.update(0.0, None, 0.0)
    assert not guidance.update(0.3, 14.0, 0.95).accepted
    assert guidance.x_mm == pytest.approx(0.0)
    assert guidance.update(0.6, 3.0, 0.9).accepted


def test_reference_moves_no_faster_than_the_rate_limit() -> None:
    guidance = LateralGuidance(0.0, 0.0)
    guidance.x_mm = 10.0  # the track jumped
    reference = [guidance.reference_mm(0.0, 1e-3) for _ in range(1000)]
    assert max(np.diff(reference)) <= guidance.config.max_rate_mm_s * 1e-3 + 1e-12
    assert reference[-1] == pytest.approx(4.0, abs=1e-9)
    with pytest.raises(ConfigError, match="alpha"):
        LateralConfig(alpha=0.0)


@pytest.mark.parametrize(
    "sweep_mm_s", [0.0, 3.0, 5.0, 6.0, 7.5, 9.0]
)  # the plan refuses > 6; the guidance holds anyway
def test_sweep_and_lateral_corrections_share_one_speed_budget(sweep_mm_s: float) -> None:
    # The track asks for a large lateral correction while the sweep moves at sweep_mm_s: the reference's lateral
    # rate is cut so that sweep + lateral stays within the budget (8 mm/s, 20 % under the 10 mm/s cap).
    guidance = LateralGuidance(0.0, 0.0)
    guidance.x_mm = 30.0
    dt = 1e-3
    y = [sweep_mm_s * dt * i for i in range(2000)]
    x = np.array([guidance.reference_mm(yi, dt) for yi in y])
    lateral_mm_s = np.abs(np.diff(x)).max() / dt
    budget = guidance.config.speed_budget_mm_s
    assert lateral_mm_s <= max(budget - sweep_mm_s, 0.0) + 1e-9  # a sweep alone above the budget gets no lateral
    assert lateral_mm_s == pytest.approx(min(guidance.config.max_rate_mm_s, max(budget - sweep_mm_s, 0.0)))


def test_the_speed_budget_is_the_plans_reference_limit() -> None:
    from controller.scan.plan import MAX_SWEEP_SPEED_MM_S, MIN_LATERAL_RATE_MM_S, REFERENCE_SPEED_LIMIT_MM_S

    config = LateralConfig()
    assert config.speed_budget_mm_s == REFERENCE_SPEED_LIMIT_MM_S
    assert config.lateral_rate_mm_s(MAX_SWEEP_SPEED_MM_S) >= MIN_LATERAL_RATE_MM_S  # the fastest plan keeps room
    with pytest.raises(ConfigError, match="speed_budget_mm_s=0"):
        LateralConfig(speed_budget_mm_s=0.0)


def test_sweep_profile_runs_at_constant_speed_with_smooth_ends() -> None:
    sweep = SweepProfile(0.0, 300.0, 3.0, ramp_s=1.0)
    assert sweep.duration_s == pytest.approx(101.0)
    t = np.linspace(0, sweep.duration_s, 20001)
    y, v = np.array([sweep.at(ti) for ti in t]).T
    assert y[0] == 0.0 and y[-1] == pytest.approx(300.0)
    np.testing.assert_allclose(np.gradient(y, t)[100:-100], v[100:-100], atol=1e-3)
    assert v.max() == pytest.approx(3.0) and v[0] == 0.0 and v[-1] == 0.0
    assert np.all(np.diff(y) >= 0)
    with pytest.raises(ConfigError, match="cranial"):
        SweepProfile(10.0, 5.0)


def test_sweep_sample_is_at_and_progress_in_one_call() -> None:
    sweep = SweepProfile(-20.0, 380.0, 3.0, ramp_s=1.0)
    for t in (-1.0, 0.0, 0.3, 1.0, 50.0, sweep.duration_s - 0.4, sweep.duration_s, sweep.duration_s + 2.0):
        assert sweep.sample(t) == (*sweep.at(t), sweep.progress(t))  # exactly: the procedure's references use it


class _Bowl:
    """A skin z = 0.02 + 0.5 κ (x² + y²) with its analytic normal."""

    kappa = 3.0

    def skin_height_m(self, x: object, y: object) -> np.ndarray:
        x, y = np.asarray(x, float), np.asarray(y, float)
        return 0.02 + 0.5 * self.kappa * (x**2 + y**2)

    def skin_normal(self, x: object, y: object) -> np.ndarray:
        x, y = np.asarray(x, float), np.asarray(y, float)
        n = np.stack([-self.kappa * x, -self.kappa * y, np.ones_like(x)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def test_surface_frame_is_normal_to_the_skin_with_y_cranial() -> None:
    T = np.eye(4)
    T[:3, 3] = (0.4, -0.2, 0.05)
    analytic = SurfaceModel(_Bowl(), T)
    gridded = SurfaceModel(_Bowl(), T, y_range_m=(-0.1, 0.1))
    for x, y in ((0.0, 0.0), (0.031, -0.047), (-0.05, 0.083)):
        a, g = analytic.frame_at(x, y), gridded.frame_at(x, y)
        R = a.R_world_probe
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(a.normal_world, _Bowl().skin_normal(x, y), atol=1e-12)
        # y_E is the cranial axis projected on the tangent plane: ⊥ n, in span(e_y, n), pointing cranially.
        assert a.cranial_world @ a.normal_world == pytest.approx(0.0, abs=1e-12) and a.cranial_world[1] > 0.9
        assert np.linalg.det(np.column_stack([a.cranial_world, [0, 1, 0], a.normal_world])) == pytest.approx(
            0, abs=1e-12
        )
        np.testing.assert_allclose(g.p_world_m, a.p_world_m, atol=5e-6)  # the 1 mm grid's interpolation
        np.testing.assert_allclose(g.R_world_probe, R, atol=2e-3)
