"""The parts of a scan whose arm is the xArm double: ``XArmRobot`` over ``DoubleSdk`` with the FT300 on the double's
pty; the rest of the simulated set-up as for the sim robot (depth camera, technician, scanner).

The simulated scanner images the probe where the double's physics has it: ``DoubleProbeWorld`` gives the
``SimUltrasoundSource`` the double's truth (tip pose and the skin's push, through ``DoubleControl.status``) on the
driver's clock. The depth camera and the technician look at a world of their own with the same phantom on the
same table (the back does not move; the arm there stays parked and is not what the scan drives).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from controller.robots.config import XArmConfig
from controller.robots.xarm import ToolMount, XArmRobot
from controller.robots.xarm.double.client import DoubleControl
from controller.scan.parts import ScanParts
from controller.sensing.surface import DepthCameraSurface
from controller.world.depth_camera import SimDepthCamera
from controller.world.parts import nominal_probe_calibration
from controller.world.probe import SimUltrasoundSource
from controller.world.sim_world import ProbeTruth, SimWorld
from controller.world.technician import SimTechnician

DOUBLE_ROBOT = "xarm-double"


class _Clock:
    """``robot.time_s`` of the world the scanner sees: the driver's clock (``time.monotonic``)."""

    @property
    def time_s(self) -> float:
        return time.monotonic()


@dataclass
class DoubleProbeWorld:
    """What ``SimUltrasoundSource`` reads of a world, taken from the double (its physics is the truth)."""

    world: SimWorld  # the phantom, its placement and the sensors' settings
    control: DoubleControl

    def __post_init__(self) -> None:
        self.config = self.world.config
        self.T_world_patient = self.world.T_world_patient
        self.robot = _Clock()
        self._physics_minus_driver_s = 0.0  # the double's physics clock less the driver's, at the last status

    def probe_truth(self) -> ProbeTruth:
        status = self.control.status()
        now = time.monotonic()
        self._physics_minus_driver_s = float(status["time_s"]) - now
        return ProbeTruth(now, np.asarray(status["T_world_tip"]), float(status["contact_force_n"]))

    def T_world_patient_at(self, t_s: float) -> Any:
        """Where the breathing patient is at driver time ``t_s``: the double moves it on its physics clock."""
        return self.world.T_world_patient_at(t_s + self._physics_minus_driver_s)


def double_scan_parts(world: SimWorld, config: XArmConfig, mount: ToolMount) -> ScanParts:
    """``world``: the same phantom the double was started on (``--phantom-dir``); ``config``: the arm's record."""
    world.robot.connect()  # the depth camera renders this world's scene
    camera = SimDepthCamera(world)
    scanner_world: Any = DoubleProbeWorld(world, DoubleControl(config.address))
    if not config.zero_wrench_at_connect:
        config = replace(config, zero_wrench_at_connect=True)  # the job checks the wrench is ~0 before it moves
    return ScanParts(
        robot=XArmRobot(config, mount=mount),
        ultrasound=SimUltrasoundSource(cast(SimWorld, scanner_world)),
        surface=DepthCameraSurface(camera, camera.nominal_calibration(DOUBLE_ROBOT)),
        region=SimTechnician(world).mark_region(),
        calibration=nominal_probe_calibration(DOUBLE_ROBOT),
    )
