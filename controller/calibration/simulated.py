"""The calibration procedures in the simulated world: what the technician does by hand on the real set-up (put
the probe on the back, place the fiducials) done by the world, then the same procedures as on hardware."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from controller.calibration.extrinsic import (
    CameraCalibrationResult,
    average_frames,
    calibrate_camera,
    locate_spheres,
    rotation_angle_deg,
)
from controller.calibration.probe import ProbeCalibrationResult, calibrate_probe, check_owner
from controller.calibration.wiggle import WiggleConfig, WiggleRecording, run_wiggle
from controller.dynamics import ArmModel
from controller.errors import CalibrationError
from controller.sensing.calibration import CameraCalibration, ProbeCalibration
from controller.types import FloatArray
from controller.world.depth_camera import SimDepthCamera
from controller.world.fiducials import FIDUCIAL_RADIUS_M, FIDUCIALS_WORLD_M, place_fiducials, remove_fiducials
from controller.world.parts import SIM_ROBOT
from controller.world.probe import SimUltrasoundSource
from controller.world.sim_world import R_WORLD_PROBE_DOWN, SimWorld

CAMERA_FRAMES = 8  # still depth frames averaged per capture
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


@dataclass(frozen=True)
class SimulatedCameraCalibration:
    result: CameraCalibrationResult
    T_world_camera_true: FloatArray

    @property
    def translation_error_mm(self) -> float:
        return 1e3 * float(np.linalg.norm(self.result.calibration.matrix[:3, 3] - self.T_world_camera_true[:3, 3]))

    @property
    def rotation_error_deg(self) -> float:
        return rotation_angle_deg(self.T_world_camera_true[:3, :3], self.result.calibration.matrix[:3, :3])


def perturbed(calibration: CameraCalibration, offset_mm: float, angle_deg: float, seed: int = 0) -> CameraCalibration:
    """``calibration`` off by ``offset_mm`` and ``angle_deg`` in random directions (an extrinsic error to inject)."""
    rng = np.random.default_rng(seed)
    direction, axis = rng.standard_normal(3), rng.standard_normal(3)
    T = calibration.matrix.copy()
    T[:3, 3] += 1e-3 * offset_mm * direction / np.linalg.norm(direction)
    T[:3, :3] = Rotation.from_rotvec(np.radians(angle_deg) * axis / np.linalg.norm(axis)).as_matrix() @ T[:3, :3]
    return calibration.with_transform(T, method=f"injected error {offset_mm:g} mm / {angle_deg:g}°")


def touch_fiducials(
    world: SimWorld, centers_world_m: FloatArray, radius_m: float, touch_error_mm: float, seed: int
) -> FloatArray:
    """The technician rests the probe face on each sphere's top (off by a seeded ``touch_error_mm`` per axis); the
    arm's forward kinematics gives the tip, the centre lies one radius along the probe axis. (n, 3) [m]."""
    model = ArmModel()
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xF1D]))
    measured = []
    for center in np.asarray(centers_world_m, float):
        T = np.eye(4)
        T[:3, :3] = R_WORLD_PROBE_DOWN
        T[:3, 3] = center + np.array([0.0, 0.0, radius_m]) + 1e-3 * touch_error_mm * rng.standard_normal(3)
        ik = model.inverse_kinematics(T, world.q_park_rad)
        if not ik.converged:
            raise CalibrationError(f"the probe cannot reach the fiducial at {center.round(3).tolist()} m")
        world.robot.reset_joint_state(ik.q_rad)
        tip = world.robot.get_observation().T_world_probe
        measured.append(tip[:3, 3] + radius_m * tip[:3, 2])
    world.robot.reset_joint_state(world.q_park_rad)
    return np.array(measured)


def calibrate_camera_in_sim(
    world: SimWorld,
    previous: CameraCalibration,
    *,
    robot: str = SIM_ROBOT,
    touch_error_mm: float = 0.3,
    seed: int = 0,
    frames: int = CAMERA_FRAMES,
) -> SimulatedCameraCalibration:
    """The extrinsic calibration in the simulated world, starting from ``previous`` (the record to improve)."""
    if previous.robot != robot:  # before anything moves
        raise CalibrationError(
            f"this camera calibration belongs to robot {previous.robot!r}, not {robot!r}; start from this robot's "
            "own record (calibrations do not carry over between arms)"
        )
    if not world.robot.is_connected:
        world.robot.connect()
    camera = SimDepthCamera(world)
    background = average_frames([camera.capture() for _ in range(frames)])
    ids = place_fiducials(world)
    try:
        scene = average_frames([camera.capture() for _ in range(frames)])
        spheres = locate_spheres(background, scene, FIDUCIAL_RADIUS_M)
        touched = touch_fiducials(world, np.asarray(FIDUCIALS_WORLD_M), FIDUCIAL_RADIUS_M, touch_error_mm, seed)
    finally:
        remove_fiducials(world, ids)
    result = calibrate_camera(previous, touched, spheres, robot=robot)
    return SimulatedCameraCalibration(result, camera.T_world_camera.copy())
