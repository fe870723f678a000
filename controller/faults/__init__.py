"""Fault injection into a running simulated scan: the evidence that every safety rule reacts, and how fast.

A test harness, kept out of the production scan package. Each fault enters at a boundary the scan already has,
through the scan's own constructor: ``rig_parts`` wraps the parts (robot, detection, solver, procedure) in
pass-throughs before the job is built, and a fault arms one of them (``controller.faults.rig``).

- ``robot`` — ``FaultyRobot`` and the simulator's witness of the contact;
- ``sensor`` — frozen, NaN, saturated F/T stream;
- ``force`` — a push on the probe, a runaway force reference, a rigid obstacle;
- ``watchdogs`` — backend silence, a dead detector, an unsolvable QP;
- ``record`` — the per-tick trace and the outcome; ``run`` — ``run_fault`` and ``ScanCheckpoint``;
- ``catalog`` — the faults of docs/safety.md's table.
"""

from controller.faults.base import Fault, FaultInjectionError
from controller.faults.catalog import FAULTS, OBSERVATIONS
from controller.faults.force import RampingPush, RigidObstacle, RunawayForce
from controller.faults.record import FaultOutcome, FaultTrace
from controller.faults.rig import FaultRig, rig_parts
from controller.faults.run import ScanCheckpoint, in_forked_copy, run_fault
from controller.faults.sensor import FrozenSensor, NanSensor, SaturatedSensor
from controller.faults.watchdogs import BackendSilence, DetectorDeath, UnsolvableQp

__all__ = [
    "FAULTS",
    "OBSERVATIONS",
    "BackendSilence",
    "DetectorDeath",
    "Fault",
    "FaultInjectionError",
    "FaultOutcome",
    "FaultRig",
    "FaultTrace",
    "FrozenSensor",
    "NanSensor",
    "RampingPush",
    "RigidObstacle",
    "RunawayForce",
    "SaturatedSensor",
    "ScanCheckpoint",
    "UnsolvableQp",
    "in_forked_copy",
    "rig_parts",
    "run_fault",
]
