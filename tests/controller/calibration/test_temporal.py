"""The probe's temporal and lateral spatial calibration from a wiggle (issue 11, "Calibration of the probe").

The simulated scanner stamps its images 80 ms late and the calibration in hand has a 2 % wrong lateral spacing; the
procedure's 10 s wiggle over L4 must recover the lag within 5 ms and the spacing within 0.5 %. (A 6 s wiggle does
not, on a breathing patient with the probe's orientation held: 3.4 ms and 0.52 %; the README has both.) Bad input
is refused with a message that says what is wrong, before the robot moves."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.calibration.probe import calibrate_probe
from controller.calibration.temporal import estimate_lag
from controller.calibration.wiggle import WiggleConfig
from controller.errors import CalibrationError
from controller.sensing.calibration import parse_calibration

TRUE_LAG_S = 0.08
SPACING_ERROR = 1.02


@pytest.fixture(scope="module")
def world(phantom_dir: Path) -> Any:
    from controller.world.config import WorldConfig
    from controller.world.sim_world import SimWorld

    world = SimWorld(WorldConfig(phantom_dir=phantom_dir, rendering="inline", image_lag_s=TRUE_LAG_S))
    world.robot.connect()
    yield world
    world.robot.disconnect()


@pytest.fixture(scope="module")
def wrong_calibration() -> Any:
    from controller.world.parts import nominal_probe_calibration

    nominal = nominal_probe_calibration()
    return nominal.with_values(spacing_lateral_mm=nominal.spacing_lateral_mm * SPACING_ERROR, method="2 % off")


@pytest.fixture(scope="module")
def calibrated(world: Any, wrong_calibration: Any) -> Any:
    from controller.calibration.simulated import calibrate_probe_in_sim

    return calibrate_probe_in_sim(world, wrong_calibration, wiggle=WiggleConfig())


def test_the_wiggle_recovers_the_lag_and_the_spacing(calibrated: Any, wrong_calibration: Any) -> None:
    result = calibrated.result
    assert abs(calibrated.lag_error_ms) <= 5.0, result.calibration
    assert abs(calibrated.spacing_error_percent) <= 0.5, result.calibration
    assert result.probe_motion_mm > 6.0  # the probe really slid ±~4 mm on the skin
    assert result.coarse_lag.correlation > 0.99
    new = result.calibration
    assert new.version == wrong_calibration.version + 1 and new.robot == "sim"
    assert new.spacing_axial_mm == wrong_calibration.spacing_axial_mm  # a lateral wiggle does not observe it
    assert "wiggle" in new.method
    assert parse_calibration(new.to_json(), robot="sim") == new  # stored and read back as it was


def test_a_still_probe_is_too_little_motion(calibrated: Any, wrong_calibration: Any) -> None:
    still = dataclasses.replace(
        calibrated.recording, probe_lateral_mm=np.zeros_like(calibrated.recording.probe_lateral_mm)
    )
    with pytest.raises(CalibrationError, match=r"moved only 0\.0 mm.*wiggle again"):
        calibrate_probe(still, wrong_calibration, robot="sim")


def test_a_calibration_of_another_robot_is_refused_before_the_arm_moves(world: Any, wrong_calibration: Any) -> None:
    from controller.calibration.simulated import calibrate_probe_in_sim

    other = dataclasses.replace(wrong_calibration, robot="xarm-7")
    q_before = world.robot.get_observation().q_rad.copy()
    with pytest.raises(CalibrationError, match="belongs to robot 'xarm-7', not 'sim'"):
        calibrate_probe_in_sim(world, other)
    np.testing.assert_array_equal(world.robot.get_observation().q_rad, q_before)


def test_a_wiggle_too_small_to_measure_is_refused_before_it_starts() -> None:
    with pytest.raises(CalibrationError, match=r"amplitude_mm=0\.5 .*too little motion"):
        WiggleConfig(amplitude_mm=0.5)


def test_a_stored_lag_above_500_ms_is_refused(wrong_calibration: Any) -> None:
    document = {**wrong_calibration.to_json(), "lag_s": 0.6}
    with pytest.raises(CalibrationError, match=r"lag_s=0\.6 s is outside 0–0\.5 s"):
        parse_calibration(document, robot="sim")


# --- the PLUS alignment on synthetic signals (fast) ---------------------------------------------------------------


def _signals(lag_s: float, noise: float = 0.02, seed: int = 3) -> tuple[Any, Any, Any, Any]:
    rng = np.random.default_rng(seed)
    t_probe = np.arange(0.0, 12.0, 0.001)
    probe = 5.0 * np.sin(2 * np.pi * 0.5 * t_probe) + 1.5 * np.sin(2 * np.pi * 0.23 * t_probe)
    t_image = np.arange(0.31, 12.0, 0.1)
    taken = t_image - lag_s
    image = -8.0 * (5.0 * np.sin(2 * np.pi * 0.5 * taken) + 1.5 * np.sin(2 * np.pi * 0.23 * taken)) + 3.0
    return t_probe, probe, t_image, image + noise * 8.0 * rng.standard_normal(len(t_image))


@pytest.mark.parametrize("lag_s", [0.0, 0.0437, 0.123, 0.31])
@pytest.mark.parametrize("metric", ["ssd", "sad"])
def test_the_alignment_finds_a_known_lag(lag_s: float, metric: Any) -> None:
    estimate = estimate_lag(*_signals(lag_s), metric=metric)
    assert abs(estimate.lag_s - lag_s) < 0.002
    assert estimate.tracker_sign == -1 and estimate.correlation > 0.99


def test_images_that_do_not_follow_the_probe_are_refused() -> None:
    t_probe, probe, t_image, _ = _signals(0.1)
    unrelated = np.random.default_rng(0).standard_normal(len(t_image))
    with pytest.raises(CalibrationError, match="does not follow the probe"):
        estimate_lag(t_probe, probe, t_image, unrelated)


def test_a_lag_beyond_the_search_is_refused() -> None:
    with pytest.raises(CalibrationError, match=r"edge of the search \(500 ms"):
        estimate_lag(*_signals(0.7, noise=0.0), signs=(-1,))
