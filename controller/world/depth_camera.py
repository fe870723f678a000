"""The simulated depth camera: PyBullet's rendered depth of the scene (the patient's skin, the arm) with a RealSense
D435-class sensor's errors — noise growing with the square of the distance, missing pixels at grazing angles, a
random dropout — in the camera's optical frame (x right, y down, z forward)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pybullet as pb

from controller.sensing.calibration import CameraCalibration, camera_calibration
from controller.sensing.surface import CameraIntrinsics, DepthFrame
from controller.types import FloatArray
from controller.world.config import DepthCameraConfig
from controller.world.sim_world import SimWorld

NEAR_M, FAR_M = 0.05, 5.0  # the render's clipping planes


def look_at(eye_m: FloatArray, target_m: FloatArray) -> FloatArray:
    """(4, 4) T_world_camera of an optical frame at ``eye`` looking at ``target`` (image up ≈ world +z)."""
    z = np.asarray(target_m, float) - np.asarray(eye_m, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:  # looking straight down: image right along world −y
        x = np.array([0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye_m
    return T


class SimDepthCamera:
    """A ``DepthCamera`` of the simulated world."""

    def __init__(self, world: SimWorld, config: DepthCameraConfig | None = None) -> None:
        self.world = world
        self.config = c = config or world.config.camera
        self.name = c.name
        self.T_world_camera = look_at(np.asarray(c.eye_world_m), np.asarray(c.target_world_m))
        fy = 0.5 * c.height_px / math.tan(math.radians(c.vertical_fov_deg) / 2)
        self.intrinsics = CameraIntrinsics(c.width_px, c.height_px, fy, fy, (c.width_px - 1) / 2, (c.height_px - 1) / 2)
        self._rng = np.random.default_rng(c.seed)

    def nominal_calibration(self, robot: str) -> CameraCalibration:
        """The camera's true pose as a calibration record (what a perfect extrinsic calibration would store)."""
        return camera_calibration(robot, self.name, self.T_world_camera, method="simulated (exact)", residual_mm=0.0)

    def start(self) -> None:
        """Nothing to start: the simulator renders on demand."""

    def stop(self) -> None:
        """Nothing to stop."""

    def capture(self) -> DepthFrame:
        c = self.config
        depth = self._render()
        depth[(depth < c.min_range_m) | (depth > c.max_range_m)] = np.nan
        depth[self._grazing(depth)] = np.nan
        noisy = depth + self._sigma_m(depth) * self._rng.standard_normal(depth.shape).astype(np.float32)
        noisy[self._rng.random(depth.shape) < c.dropout] = np.nan
        return DepthFrame(noisy.astype(np.float32), self.intrinsics, self.world.robot.time_s, self.name)

    # --- internals -------------------------------------------------------------------------------------------

    def _render(self) -> npt.NDArray[np.float32]:
        c = self.config
        T = self.T_world_camera
        eye, forward, down = T[:3, 3], T[:3, 2], T[:3, 1]
        client = self.world.robot.client_id
        view = pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist(), physicsClientId=client)
        projection = pb.computeProjectionMatrixFOV(
            c.vertical_fov_deg, c.width_px / c.height_px, NEAR_M, FAR_M, physicsClientId=client
        )
        _, _, _, buffer, _ = pb.getCameraImage(
            c.width_px, c.height_px, view, projection, renderer=pb.ER_TINY_RENDERER, physicsClientId=client
        )
        d = np.reshape(np.asarray(buffer, dtype=np.float64), (c.height_px, c.width_px))
        z_eye = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * d)  # OpenGL depth buffer to distance along the axis
        z_eye[d >= 1.0 - 1e-9] = np.nan  # background: nothing there
        return z_eye.astype(np.float32)

    def _sigma_m(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        c = self.config
        return (np.nan_to_num(depth) ** 2 * c.disparity_noise_px / (self.intrinsics.fy_px * c.baseline_m)).astype(
            np.float32
        )

    def _grazing(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.bool_]:
        """Pixels whose surface the camera sees at more than ``grazing_limit_deg`` from its normal (stereo matching
        fails there), from the normals of the rendered depth's point grid."""
        k = self.intrinsics
        v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
        z = depth.astype(np.float64)
        points = np.stack(((u - k.cx_px) * z / k.fx_px, (v - k.cy_px) * z / k.fy_px, z), axis=-1)
        du = np.gradient(points, axis=1)
        dv = np.gradient(points, axis=0)
        normal = np.cross(du, dv)
        norm = np.linalg.norm(normal, axis=-1)
        ray = points / np.linalg.norm(points, axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.abs(np.sum(normal * ray, axis=-1)) / norm
        limit = math.cos(math.radians(self.config.grazing_limit_deg))
        return ~np.isfinite(cos) | (cos < limit)
