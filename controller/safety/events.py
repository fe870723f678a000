"""What the safety layer says each tick: a verdict, the events behind it, and for a stop what the scan must do."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Verdict(enum.IntEnum):
    """Ordered by severity, so the tick's verdict is the max over the rules.

    CONTINUE: command as planned. WARN: command as planned, tell the operator. HOLD: stop advancing (hold pose and
    force, no new sweep progress) until the cause clears. STOP: controlled stop, lift-off along the probe axis,
    retract; latched until a person acknowledges it.
    """

    CONTINUE = 0
    WARN = 1
    HOLD = 2
    STOP = 3


class Rule(enum.Enum):
    FORCE = "force"
    FORCE_RATE = "force_rate"
    TORQUE_TILT = "torque_tilt"
    TORQUE_TWIST = "torque_twist"
    SENSOR_NONFINITE = "sensor_nonfinite"
    SENSOR_STALE = "sensor_stale"
    SENSOR_SATURATED = "sensor_saturated"
    SENSOR_BIAS = "sensor_bias"
    ZERO_CHECK_MISSING = "zero_check_missing"
    STATE_NONFINITE = "state_nonfinite"
    PROBE_SPEED = "probe_speed"
    JOINT_LIMIT = "joint_limit"
    WORKSPACE = "workspace"
    HEARTBEAT = "heartbeat"
    DETECTOR = "detector"
    QP_FAILURE = "qp_failure"
    # Not the monitor's: the robot's own controller stopped or dropped (e-stop, collision, a joint limit, a lost
    # connection). The scan records it as a stop like the monitor's own.
    ROBOT_FAULT = "robot_fault"
    ACKNOWLEDGED = "acknowledged"


class Phase(enum.Enum):
    """Where the scan is; the worker tells the monitor. Some rules apply only in some phases."""

    IDLE = "idle"
    APPROACH = "approach"
    CONTACT = "contact"
    SWEEP = "sweep"
    RETRACT = "retract"

    @property
    def in_contact(self) -> bool:
        return self in (Phase.CONTACT, Phase.SWEEP)


@dataclass(frozen=True, slots=True)
class SafetyEvent:
    """One rule outside its limit at one tick: ``value`` against ``limit`` in the rule's unit (``unit``)."""

    rule: Rule
    verdict: Verdict
    value: float
    limit: float
    unit: str
    time_s: float
    tick: int
    detail: str = ""


@dataclass(frozen=True, slots=True)
class StopRequest:
    """What the scan needs to stop safely: never a drop, always a controlled stop then lift-off and retract.

    ``retract_direction_world`` is the unit vector the probe lifts off along: minus the probe axis (the probe
    z axis points into the patient), from the last finite probe pose.
    """

    reason: Rule
    detail: str
    time_s: float
    tick: int
    retract_direction_world: tuple[float, float, float]
    lift_off_m: float
    retract_m: float
    max_speed_m_s: float
    max_decel_m_s2: float


@dataclass(frozen=True, slots=True)
class SafetyDecision:
    """The monitor's answer for one tick. ``events`` holds every rule not at CONTINUE this tick."""

    verdict: Verdict
    events: tuple[SafetyEvent, ...] = ()
    stop: StopRequest | None = None

    @property
    def may_move(self) -> bool:
        """Whether the planned command may be sent unchanged (CONTINUE or WARN)."""
        return self.verdict <= Verdict.WARN


CONTINUE_DECISION = SafetyDecision(Verdict.CONTINUE)
"""Shared answer for the common tick: nothing to report, nothing allocated."""
