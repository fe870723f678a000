"""The safety layer: limits (``SafetyConfig``), the per-tick rule engine (``SafetyMonitor``) and the command filter
that keeps commanded probe motion inside the workspace and under the speed cap (``CommandFilter``)."""

from controller.safety.config import (
    HARD_FORCE_CEILING_N,
    Box,
    ForceLimits,
    MotionLimits,
    RetractPlan,
    SafetyConfig,
    SensorHealthLimits,
    TorqueLimits,
    WatchdogLimits,
)
from controller.safety.events import (
    CONTINUE_DECISION,
    Phase,
    Rule,
    SafetyDecision,
    SafetyEvent,
    StopRequest,
    Verdict,
)
from controller.safety.filter import CommandFilter, FilteredCommand, FilterLimits
from controller.safety.monitor import SafetyMonitor

__all__ = [
    "CONTINUE_DECISION",
    "HARD_FORCE_CEILING_N",
    "Box",
    "CommandFilter",
    "FilterLimits",
    "FilteredCommand",
    "ForceLimits",
    "MotionLimits",
    "Phase",
    "RetractPlan",
    "Rule",
    "SafetyConfig",
    "SafetyDecision",
    "SafetyEvent",
    "SafetyMonitor",
    "SensorHealthLimits",
    "StopRequest",
    "TorqueLimits",
    "Verdict",
    "WatchdogLimits",
]
