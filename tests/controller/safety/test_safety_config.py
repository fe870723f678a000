from __future__ import annotations

import dataclasses

import pytest

from controller.errors import ConfigError, ProtectionDisabled, SafetyConfigError
from controller.safety import (
    HARD_FORCE_CEILING_N,
    Box,
    ForceLimits,
    MotionLimits,
    SafetyConfig,
    SensorHealthLimits,
    TorqueLimits,
    WatchdogLimits,
)


def test_defaults_are_the_issue_numbers_and_pass_scan_validation() -> None:
    config = SafetyConfig()
    assert (config.force.warn_n, config.force.stop_n) == (18.0, 25.0)
    assert config.sensor.stale_periods == 3.0
    assert config.motion.speed_near_patient_m_s == pytest.approx(0.010)
    assert config.watchdog.heartbeat_timeout_s == pytest.approx(0.200)
    config.validate_for_scan()


@pytest.mark.parametrize("stop_n", [30.01, 35.0, 1e6, float("inf")])
def test_no_setting_raises_the_stop_force_above_the_hard_ceiling(stop_n: float) -> None:
    with pytest.raises(SafetyConfigError, match="stop_n"):
        ForceLimits(stop_n=stop_n)


def test_the_ceiling_itself_is_allowed_and_is_30_n() -> None:
    assert HARD_FORCE_CEILING_N == 30.0
    assert ForceLimits(warn_n=20.0, stop_n=30.0).stop_n == 30.0


@pytest.mark.parametrize(
    "build",
    [
        lambda: ForceLimits(warn_n=25.0, stop_n=25.0),
        lambda: ForceLimits(warn_n=float("nan")),
        lambda: ForceLimits(max_rise_rate_n_s=0.0),
        lambda: TorqueLimits(warn_tilt_nm=2.0, stop_tilt_nm=1.0),
        lambda: SensorHealthLimits(stale_periods=0.5),
        lambda: MotionLimits(speed_near_patient_m_s=0.5, speed_far_m_s=0.25),
        lambda: MotionLimits(speed_retreat_m_s=0.005),  # a retreat cap under the near-patient cap
        lambda: MotionLimits(joint_limits_rad=((0.0, 0.05),), joint_margin_rad=0.05),
        lambda: WatchdogLimits(qp_fail_hold_ticks=5, qp_fail_stop_ticks=5),
        lambda: WatchdogLimits(detector_hold_after_s=2.0, detector_stop_after_s=1.0),
        lambda: Box(lo_m=(0.0, 0.0, 1.0), hi_m=(1.0, 1.0, 0.5)),
    ],
)
def test_invalid_limits_are_refused_with_a_config_error(build) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError):
        build()


@pytest.mark.parametrize(
    ("replace", "name"),
    [
        ({"force": ForceLimits(enabled=False)}, "force"),
        ({"force": ForceLimits(rate_enabled=False)}, "force.rate"),
        ({"torque": TorqueLimits(enabled=False)}, "torque"),
        ({"sensor": SensorHealthLimits(enabled=False)}, "sensor"),
        ({"sensor": SensorHealthLimits(zero_check_required=False)}, "sensor.zero_check_required"),
        ({"motion": MotionLimits(enabled=False)}, "motion"),
        ({"motion": MotionLimits(joint_limits_rad=())}, "motion.joint_limits_rad"),
        ({"watchdog": WatchdogLimits(enabled=False)}, "watchdog"),
    ],
)
def test_a_scan_cannot_start_with_any_protection_disabled(replace: dict[str, object], name: str) -> None:
    config = dataclasses.replace(SafetyConfig(), **replace)  # type: ignore[arg-type]
    assert name in " ".join(config.disabled_protections())
    with pytest.raises(ProtectionDisabled, match=name.replace(".", r"\.")):
        config.validate_for_scan()
