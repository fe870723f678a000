"""The fault rig: a scan's parts wrapped once, before the job is built, so that faults can be armed later.

``rig_parts(plan, parts)`` wraps the robot (``FaultyRobot``), the detection (``SwitchableDetection``), the QP solver
(``ArmableSolver``) and the scan procedure (``RunawayReference``) in pass-throughs and returns the rig with the
wrapped parts; the job is built from those with its ordinary constructor. A fault arms one of the wrappers; nothing
replaces a job's attributes after the fact.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from controller.control import ControllerConfig
from controller.faults.force import RunawayReference
from controller.faults.robot import FaultyRobot
from controller.faults.watchdogs import ArmableSolver, SwitchableDetection
from controller.qp.solvers import make_solver
from controller.scan.detection import make_detection
from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan


@dataclass
class FaultRig:
    robot: FaultyRobot
    detection: SwitchableDetection
    solver: ArmableSolver
    procedure: RunawayReference | None = None  # set when the job wraps its procedure


def rig_parts(
    plan: ScanPlan, parts: ScanParts, controller_config: ControllerConfig | None = None
) -> tuple[FaultRig, ScanParts]:
    config = controller_config or ControllerConfig()
    rig = FaultRig(
        robot=FaultyRobot(parts.robot),
        detection=SwitchableDetection(parts.detection or make_detection(plan.imaging, parts.calibration)),
        solver=ArmableSolver(parts.solver or make_solver(config.solver)),
    )

    def wrap(procedure: Any) -> RunawayReference:
        rig.procedure = RunawayReference(procedure)
        return rig.procedure

    return rig, replace(parts, robot=rig.robot, detection=rig.detection, solver=rig.solver, wrap_procedure=wrap)
