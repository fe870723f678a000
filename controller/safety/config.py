"""Typed limits of the safety layer, checked when built; ``validate_for_scan`` refuses any disabled protection.

Defaults come from issue 8. Frames: ``world`` is the robot base (z up); the probe axis is the probe frame's z,
pointing out of the face into the patient (see ``controller.robots.base``). The default boxes follow the
Section IV-A geometry: the scanned surface is the plane x = 0.6 m with its normal along world x, the sweep
starts at [0.6, 0, 0.6] m and slides along +z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from controller.errors import ProtectionDisabled, SafetyConfigError
from controller.robots.config import XARM6_JOINT_LIMITS_RAD

HARD_FORCE_CEILING_N = 30.0
"""[N] No configuration may set the stop force above this; it is a constant, not a setting."""


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise SafetyConfigError(message)


def _positive(name: str, value: float) -> None:
    _require(math.isfinite(value) and value > 0, f"{name}={value!r} must be a finite number > 0")


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in world coordinates [m]."""

    lo_m: tuple[float, float, float]
    hi_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        _require(len(self.lo_m) == 3 and len(self.hi_m) == 3, f"Box needs 3 lower and 3 upper bounds, got {self}")
        for axis, lo, hi in zip("xyz", self.lo_m, self.hi_m, strict=True):
            _require(
                math.isfinite(lo) and math.isfinite(hi) and lo < hi,
                f"Box {axis}: lower {lo!r} m must be finite and below upper {hi!r} m",
            )

    def contains(self, p_m: tuple[float, float, float] | list[float]) -> bool:
        x, y, z = p_m
        lo, hi = self.lo_m, self.hi_m
        return lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]


@dataclass(frozen=True, eq=False)
class SurfaceZone:
    """The space within ``margin_m`` above a measured surface (the patient's back): a grid of the surface's highest
    world z over each cell of a world-xy grid (``heights_m`` (ny, nx), cell ``step_m``, first cell at ``x0_m``,
    ``y0_m``), so that "near the patient" follows the back's own shape — a box over a whole lordotic back would put
    the air above the lumbar spine inside it. Outside the grid nothing is near."""

    x0_m: float
    y0_m: float
    step_m: float
    heights_m: tuple[tuple[float, ...], ...]
    margin_m: float

    def __post_init__(self) -> None:
        _require(self.step_m > 0 and self.margin_m > 0, f"SurfaceZone step {self.step_m} and margin must be > 0")
        _require(len(self.heights_m) >= 1 and len(self.heights_m[0]) >= 1, "SurfaceZone needs at least one cell")
        object.__setattr__(self, "_grid", np.asarray(self.heights_m, dtype=float))

    def contains(self, p_m: tuple[float, float, float] | list[float]) -> bool:
        x, y, z = p_m
        grid = self._grid  # type: ignore[attr-defined]
        i, j = int((y - self.y0_m) // self.step_m), int((x - self.x0_m) // self.step_m)
        if not (0 <= i < grid.shape[0] and 0 <= j < grid.shape[1]):
            return False
        return bool(z <= grid[i, j] + self.margin_m)


@dataclass(frozen=True)
class ForceLimits:
    """Envelope on the measured contact force magnitude |f| [N] and on how fast it rises [N/s]."""

    enabled: bool = True
    warn_n: float = 18.0
    stop_n: float = 25.0  # controlled stop, then lift-off and retract along the probe axis
    rate_enabled: bool = True
    max_rise_rate_n_s: float = 250.0  # rise of |f| over ``rate_window_s``; a push into a rigid obstacle is faster
    rate_window_s: float = 0.01

    def __post_init__(self) -> None:
        _positive("force.warn_n", self.warn_n)
        _positive("force.stop_n", self.stop_n)
        _require(
            self.stop_n <= HARD_FORCE_CEILING_N,
            f"force.stop_n={self.stop_n} N is above the hard ceiling of {HARD_FORCE_CEILING_N} N; "
            f"allowed: 0 < stop_n <= {HARD_FORCE_CEILING_N}",
        )
        _require(self.warn_n < self.stop_n, f"force.warn_n={self.warn_n} N must be below force.stop_n={self.stop_n} N")
        _positive("force.max_rise_rate_n_s", self.max_rise_rate_n_s)
        _positive("force.rate_window_s", self.rate_window_s)


@dataclass(frozen=True)
class TorqueLimits:
    """Torque about the probe face (probe frame, taken at the tip) [N·m]: tilt = |(τx, τy)|, twist = |τz|."""

    enabled: bool = True
    warn_tilt_nm: float = 1.0
    stop_tilt_nm: float = 1.5
    warn_twist_nm: float = 0.3
    stop_twist_nm: float = 0.5

    def __post_init__(self) -> None:
        for name in ("warn_tilt_nm", "stop_tilt_nm", "warn_twist_nm", "stop_twist_nm"):
            _positive(f"torque.{name}", getattr(self, name))
        _require(self.warn_tilt_nm < self.stop_tilt_nm, "torque.warn_tilt_nm must be below torque.stop_tilt_nm")
        _require(self.warn_twist_nm < self.stop_twist_nm, "torque.warn_twist_nm must be below torque.stop_twist_nm")


@dataclass(frozen=True)
class SensorHealthLimits:
    """F/T sensor health: fresh samples, finite values, inside its range, bias checked before contact."""

    enabled: bool = True
    # Stop when no new sample (``wrench_seq`` unchanged) has come for this many of the sensor's own sample periods:
    # counted in time, not ticks, because a sensor may sample slower than the loop ticks (the FT300 at 100 Hz under a
    # 200 Hz xArm loop: one late USB-serial frame must not stop a scan, three missing ones must).
    stale_periods: float = 3.0
    saturation_force_n: float = 285.0  # 95 % of the FT300's ±300 N range; |f| bounds every sensor axis
    saturation_torque_nm: float = 28.5  # 95 % of the FT300's ±30 N·m range
    zero_check_required: bool = True  # contact is refused until ``zero_check`` passed in this scan
    max_bias_force_n: float = 1.0  # free-air reading after zeroing; more means the bias drifted
    max_bias_torque_nm: float = 0.05

    def __post_init__(self) -> None:
        _require(self.stale_periods >= 1.0, f"sensor.stale_periods={self.stale_periods} must be >= 1 (sample periods)")
        _positive("sensor.saturation_force_n", self.saturation_force_n)
        _positive("sensor.saturation_torque_nm", self.saturation_torque_nm)
        _positive("sensor.max_bias_force_n", self.max_bias_force_n)
        _positive("sensor.max_bias_torque_nm", self.max_bias_torque_nm)


def _default_workspace() -> Box:
    # In front of the scanned surface (x = 0.6 m) and around the sweep; the tip may press at most 30 mm into it.
    return Box(lo_m=(0.25, -0.30, 0.20), hi_m=(0.63, 0.30, 1.00))


def _default_near_patient() -> Box:
    # Within 80 mm of the surface: the slow zone.
    return Box(lo_m=(0.52, -0.30, 0.20), hi_m=(0.63, 0.30, 1.00))


@dataclass(frozen=True)
class MotionLimits:
    """Probe speed, joint range and workspace. Speeds are of the probe tip in world [m/s]."""

    enabled: bool = True
    speed_near_patient_m_s: float = 0.010  # the cap near the patient (in ``near_patient`` or in contact)
    speed_far_m_s: float = 0.25
    speed_stop_factor: float = 1.5  # measured speed above cap × factor stops; above the cap it warns
    # While the skin pushes the probe back along its axis (pressing at least ``contact_force_n``), the probe's motion
    # along that axis away from the patient is a compliant retreat, not the robot driving into or across the patient:
    # it is held to this cap instead (the across-axis part and any motion towards the patient keep the near cap).
    # The sudden movement (8 mm in 0.4 s) peaks at 31 mm/s, 37 mm/s with the breath on top.
    speed_retreat_m_s: float = 0.050
    speed_window_s: float = 0.02  # speed is measured as displacement over this window, not per tick
    contact_force_n: float = 1.0  # |f| above this counts as near the patient wherever the probe is
    workspace: Box = field(default_factory=_default_workspace)
    near_patient: Box | SurfaceZone = field(default_factory=_default_near_patient)
    joint_limits_rad: tuple[tuple[float, float], ...] = XARM6_JOINT_LIMITS_RAD
    joint_margin_rad: float = 0.05

    def __post_init__(self) -> None:
        _positive("motion.speed_near_patient_m_s", self.speed_near_patient_m_s)
        _positive("motion.speed_far_m_s", self.speed_far_m_s)
        _require(
            self.speed_near_patient_m_s <= self.speed_far_m_s,
            "motion.speed_near_patient_m_s must not exceed motion.speed_far_m_s",
        )
        _require(
            self.speed_near_patient_m_s <= self.speed_retreat_m_s <= self.speed_far_m_s,
            f"motion.speed_retreat_m_s={self.speed_retreat_m_s} must lie between speed_near_patient_m_s "
            f"({self.speed_near_patient_m_s}) and speed_far_m_s ({self.speed_far_m_s})",
        )
        _require(self.speed_stop_factor >= 1.0, f"motion.speed_stop_factor={self.speed_stop_factor} must be >= 1")
        _positive("motion.speed_window_s", self.speed_window_s)
        _positive("motion.contact_force_n", self.contact_force_n)
        _require(self.joint_margin_rad >= 0, f"motion.joint_margin_rad={self.joint_margin_rad} must be >= 0")
        for j, (lo, hi) in enumerate(self.joint_limits_rad):
            _require(
                lo + self.joint_margin_rad < hi - self.joint_margin_rad,
                f"motion.joint_limits_rad[{j}]=({lo}, {hi}) leaves no range inside the margin {self.joint_margin_rad}",
            )


@dataclass(frozen=True)
class WatchdogLimits:
    """Silence of the backend and the detector, and failed QP solves."""

    enabled: bool = True
    heartbeat_timeout_s: float = 0.200
    detector_hold_after_s: float = 0.30  # three missed frames at 10 Hz during a sweep: hold
    detector_stop_after_s: float = 1.00
    qp_fail_hold_ticks: int = 1
    qp_fail_stop_ticks: int = 10

    def __post_init__(self) -> None:
        _positive("watchdog.heartbeat_timeout_s", self.heartbeat_timeout_s)
        _positive("watchdog.detector_hold_after_s", self.detector_hold_after_s)
        _require(
            self.detector_hold_after_s < self.detector_stop_after_s,
            "watchdog.detector_hold_after_s must be below watchdog.detector_stop_after_s",
        )
        _require(self.qp_fail_hold_ticks >= 1, "watchdog.qp_fail_hold_ticks must be >= 1")
        _require(
            self.qp_fail_stop_ticks > self.qp_fail_hold_ticks,
            "watchdog.qp_fail_stop_ticks must be above watchdog.qp_fail_hold_ticks",
        )


@dataclass(frozen=True)
class RetractPlan:
    """What the scan does after a stop: decelerate, lift off along the probe axis, then retract."""

    lift_off_m: float = 0.020
    retract_m: float = 0.100
    max_speed_m_s: float = 0.020
    max_decel_m_s2: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            _positive(f"retract.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class SafetyConfig:
    force: ForceLimits = field(default_factory=ForceLimits)
    torque: TorqueLimits = field(default_factory=TorqueLimits)
    sensor: SensorHealthLimits = field(default_factory=SensorHealthLimits)
    motion: MotionLimits = field(default_factory=MotionLimits)
    watchdog: WatchdogLimits = field(default_factory=WatchdogLimits)
    retract: RetractPlan = field(default_factory=RetractPlan)

    def disabled_protections(self) -> list[str]:
        """Names of the protections that are switched off."""
        off = [
            name
            for name, on in (
                ("force", self.force.enabled),
                ("force.rate", self.force.rate_enabled),
                ("torque", self.torque.enabled),
                ("sensor", self.sensor.enabled),
                ("sensor.zero_check_required", self.sensor.zero_check_required),
                ("motion", self.motion.enabled),
                ("watchdog", self.watchdog.enabled),
            )
            if not on
        ]
        if len(self.motion.joint_limits_rad) == 0:
            off.append("motion.joint_limits_rad (empty)")
        return off

    def validate_for_scan(self) -> None:
        """Raise ``ProtectionDisabled`` unless every protection is on; the worker calls this before a scan."""
        off = self.disabled_protections()
        if off:
            raise ProtectionDisabled(
                f"a scan needs every protection on; disabled: {', '.join(off)}. "
                "Disabled protections are allowed only outside scans (bench, teach)."
            )
