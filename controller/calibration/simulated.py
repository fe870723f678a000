"""The calibration procedures in the simulated world: what the technician does by hand on the real set-up (put
the probe on the back, place the fiducials) done by the world, then the same procedures as on hardware."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.calibration.probe import ProbeCalibrationResult, calibrate_probe, check_owner
from controller.calibration.wiggle import WiggleConfig, WiggleRecording, run_wiggle
from controller.dynamics import ArmModel
from controller.errors import CalibrationError
from controller.sensing.calibration import ProbeCalibration
from controller.world.parts import SIM_ROBOT
from controller.world.probe import SimUltrasoundSource
from controller.world.sim_world import R_WORLD_PROBE_DOWN, SimWorld

WIGGLE_LEVEL = "L4"  # a lumbar spinous process: shallow, in view across the whole wiggle


def place_probe_on_spine(world: SimWorld, level: str = WIGGLE_LEVEL, model: ArmModel | None = None) -> None:
    """The technician's part: rest the probe on the skin over ``level``'s spinous process, pointing down (a
    teleport of the simulated arm, as a hand guiding it in teach mode would leave it)."""
    names = [lv.name for lv in world.truth.levels]
    if level not in names:
        raise CalibrationError(f"the phantom has no level {level!r}; its levels are {names[0]}–{names[-1]}")
    tip = world.truth.level(level).sp_tip_mm
    T = np.eye(4)
    T[:3, :3] = R_WORLD_PROBE_DOWN
    T[:3, 3] = world.patient_point_world_m(float(tip[0]), float(tip[1])) + np.array([0.0, 0.0, 0.001])
    ik = (model or ArmModel()).inverse_kinematics(T, world.q_park_rad)
    if not ik.converged:
        raise CalibrationError(f"the probe cannot reach the skin over {level}")
    world.robot.reset_joint_state(ik.q_rad)


@dataclass(frozen=True)
class SimulatedProbeCalibration:
    result: ProbeCalibrationResult
    recording: WiggleRecording
    true_lag_s: float
    true_spacing_lateral_mm: float

    @property
    def lag_error_ms(self) -> float:
        return 1e3 * (self.result.calibration.lag_s - self.true_lag_s)

    @property
    def spacing_error_percent(self) -> float:
        return 100.0 * (self.result.calibration.spacing_lateral_mm / self.true_spacing_lateral_mm - 1.0)


def calibrate_probe_in_sim(
    world: SimWorld,
    calibration: ProbeCalibration,
    *,
    robot: str = SIM_ROBOT,
    wiggle: WiggleConfig | None = None,
    level: str = WIGGLE_LEVEL,
) -> SimulatedProbeCalibration:
    """The probe calibration on the simulated arm, starting from ``calibration`` (the record to improve). The
    world's scanner images at 0.125 mm per pixel (its truth) with ``image_lag_s`` stamping lag."""
    check_owner(calibration, robot)  # before anything moves
    model = ArmModel()
    if not world.robot.is_connected:
        world.robot.connect()
    place_probe_on_spine(world, level, model)
    recording = run_wiggle(world.robot, SimUltrasoundSource(world), wiggle, model)
    result = calibrate_probe(recording, calibration, robot=robot)
    truth = ProbeCalibration(robot, calibration.probe)  # the simulated scanner's own geometry
    return SimulatedProbeCalibration(result, recording, world.config.image_lag_s, truth.spacing_lateral_mm)
