"""The faults of docs/safety.md's table, each with a test, and the observations no rule stops."""

from __future__ import annotations

from collections.abc import Callable

from controller.faults.base import Fault
from controller.faults.force import RampingPush, RigidObstacle, RunawayForce
from controller.faults.sensor import FrozenSensor, NanSensor, SaturatedSensor
from controller.faults.watchdogs import BackendSilence, DetectorDeath, UnsolvableQp

FAULTS: dict[str, Callable[[], Fault]] = {
    "rigid_obstacle": RigidObstacle,
    "ramping_push_out": lambda: RampingPush(rate_n_s=40.0, direction="out"),
    "runaway_force": RunawayForce,
    "frozen_sensor": FrozenSensor,
    "nan_sensor": NanSensor,
    "saturated_sensor": SaturatedSensor,
    "backend_silent": BackendSilence,
    "detector_dies": DetectorDeath,
    "unsolvable_qp": UnsolvableQp,
}
"""The faults of the docs' table (each with a test), in its order; fresh instances from the factories."""

OBSERVATIONS: dict[str, Callable[[], Fault]] = {
    "obstacle_ahead": lambda: RigidObstacle(gap_mm=1.0, height_mm=3.0),
    "ramping_push_in": lambda: RampingPush(rate_n_s=10.0, direction="in"),
}
"""Faults no rule stops (or not for the fault's own reason), kept to measure what happens (docs/safety.md)."""
