"""Camera-to-robot extrinsic calibration: fiducials touched with the probe tip and seen by the depth camera.

The procedure (real and simulated alike): with the arm out of the way, the depth camera captures the scene (the
mean of a few still frames) before and after a few small spheres (fiducials, radius known) are placed around the
patient, spread in all three directions. Each sphere is found in the camera's point cloud (the pixels that came
nearer than the background, one connected blob a sphere) and its centre fitted with the known radius
(``scipy.optimize.least_squares``). The technician then rests the probe face on the top of each sphere in teach
mode: the arm's forward kinematics gives the tip, and the centre lies one radius further along the probe axis. The
two point sets are registered rigidly (Kabsch, ``scipy.spatial.transform.Rotation.align_vectors`` on the centred
points), which is ``T_robot_camera``.

The correspondence comes from the calibration in hand: the camera's centres mapped through it land next to their
touched centres (a 1 cm / 2° error moves them by ~2 cm; the fiducials are placed ≥ 6 cm apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from controller.errors import CalibrationError
from controller.sensing.calibration import CameraCalibration
from controller.sensing.surface import DepthFrame, deproject
from controller.types import FloatArray

MIN_FIDUCIALS = 4
NEARER_THAN_BACKGROUND_M = 0.008  # ~5 σ of the depth noise at 0.5 m
MIN_BLOB_PIXELS = 40
MAX_FIT_RESIDUAL_MM = 3.0  # RMS of the registration; more means a wrong touch or a wrong match
MIN_SPREAD_M = 0.03  # the point set's smallest standard deviation along its principal axes (not flat, not a line)
MAX_MATCH_DISTANCE_M = 0.05


@dataclass(frozen=True)
class SphereFinding:
    center_camera_m: FloatArray  # (3,)
    pixels: int
    residual_mm: float  # RMS distance of the blob's points from the fitted sphere's surface


@dataclass(frozen=True)
class RigidFit:
    T_robot_camera: FloatArray  # (4, 4)
    residual_mm: float  # RMS over the pairs
    max_residual_mm: float
    pairs: int


@dataclass(frozen=True)
class CameraCalibrationResult:
    calibration: CameraCalibration  # the new version
    previous: CameraCalibration
    fit: RigidFit
    spheres: tuple[SphereFinding, ...]

    @property
    def change_mm(self) -> float:
        return 1e3 * float(np.linalg.norm(self.calibration.matrix[:3, 3] - self.previous.matrix[:3, 3]))

    @property
    def change_deg(self) -> float:
        return rotation_angle_deg(self.previous.matrix[:3, :3], self.calibration.matrix[:3, :3])


def rotation_angle_deg(R_a: FloatArray, R_b: FloatArray) -> float:
    return float(np.degrees(Rotation.from_matrix(R_a.T @ R_b).magnitude()))


def average_frames(frames: list[DepthFrame]) -> DepthFrame:
    """The per-pixel mean of still frames (the depth noise is mostly temporal: averaging n frames divides it by
    √n); a pixel missing in more than half of them stays missing."""
    stack = np.stack([np.asarray(f.depth_m, float) for f in frames])
    valid = np.isfinite(stack) & (stack > 0)
    with np.errstate(invalid="ignore"):
        mean = np.where(valid, stack, 0.0).sum(axis=0) / valid.sum(axis=0)
    mean[valid.sum(axis=0) * 2 <= len(frames)] = np.nan
    last = frames[-1]
    return DepthFrame(mean.astype(np.float32), last.intrinsics, last.time_s, last.camera)


def locate_spheres(background: DepthFrame, scene: DepthFrame, radius_m: float) -> list[SphereFinding]:
    """The spheres that appeared between ``background`` and ``scene`` (same camera, same pose), camera frame."""
    if background.depth_m.shape != scene.depth_m.shape:
        raise CalibrationError("the background and the fiducial scene are not from the same camera")
    before = np.asarray(background.depth_m, float)
    after = np.asarray(scene.depth_m, float)
    seen = np.isfinite(after) & (after > 0)
    with np.errstate(invalid="ignore"):
        nearer = seen & (~np.isfinite(before) | (before - after > NEARER_THAN_BACKGROUND_M))
    nearer = ndimage.binary_opening(nearer, iterations=1)  # isolated noisy pixels are not a sphere
    labels, count = ndimage.label(nearer)
    found = []
    for label in range(1, count + 1):
        blob = labels == label
        pixels = int(blob.sum())
        if pixels < MIN_BLOB_PIXELS:
            continue
        points = deproject(DepthFrame(np.where(blob, after, np.nan).astype(np.float32), scene.intrinsics, 0, ""))
        found.append(_fit_sphere(points, radius_m, pixels))
    return found


def _fit_sphere(points: FloatArray, radius_m: float, pixels: int) -> SphereFinding:
    centroid = points.mean(axis=0)
    guess = centroid * (1.0 + radius_m / np.linalg.norm(centroid))  # the centre lies behind the seen cap

    def residual(c: FloatArray) -> FloatArray:
        return np.asarray(np.linalg.norm(points - c, axis=1) - radius_m)

    fit = least_squares(residual, guess, loss="soft_l1", f_scale=0.002)
    rms = float(np.sqrt(np.mean(residual(fit.x) ** 2)))
    return SphereFinding(np.asarray(fit.x), pixels, 1e3 * rms)


def register_points(points_robot_m: FloatArray, points_camera_m: FloatArray) -> RigidFit:
    """``T_robot_camera`` mapping the camera's points onto the robot's (paired row by row), least squares."""
    a, b = np.asarray(points_robot_m, float), np.asarray(points_camera_m, float)
    n = len(a)
    if n < MIN_FIDUCIALS or b.shape != a.shape:
        raise CalibrationError(
            f"{n} fiducial pairs; at least {MIN_FIDUCIALS} are needed (spread around the patient, not in a line)"
        )
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    spread = np.linalg.svd(a - ca, compute_uv=False) / np.sqrt(n)
    if spread[1] < MIN_SPREAD_M:
        raise CalibrationError(
            f"the fiducials lie almost on a line (spread {1e3 * spread[1]:.0f} mm across it, need ≥ "
            f"{1e3 * MIN_SPREAD_M:.0f} mm): spread them around the patient and calibrate again"
        )
    rotation, _ = Rotation.align_vectors(a - ca, b - cb)
    T = np.eye(4)
    T[:3, :3] = rotation.as_matrix()
    T[:3, 3] = ca - T[:3, :3] @ cb
    errors = np.linalg.norm(a - (b @ T[:3, :3].T + T[:3, 3]), axis=1)
    return RigidFit(T, 1e3 * float(np.sqrt(np.mean(errors**2))), 1e3 * float(errors.max()), n)


def match_fiducials(
    previous: CameraCalibration, centers_robot_m: FloatArray, centers_camera_m: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Pairs (robot, camera) by proximity through the calibration in hand; one to one, or refused."""
    robot = np.asarray(centers_robot_m, float)
    mapped = np.asarray(centers_camera_m, float) @ previous.matrix[:3, :3].T + previous.matrix[:3, 3]
    distance = np.linalg.norm(robot[:, None, :] - mapped[None, :, :], axis=2)
    nearest = distance.argmin(axis=1)
    if len(set(nearest.tolist())) != len(nearest) or np.any(distance.min(axis=1) > MAX_MATCH_DISTANCE_M):
        raise CalibrationError(
            f"the touched fiducials do not match the {len(mapped)} the camera sees within "
            f"{1e3 * MAX_MATCH_DISTANCE_M:.0f} mm through the current calibration: check that every fiducial is in "
            "view and touched once, or start from the mount's nominal calibration"
        )
    return robot, np.asarray(centers_camera_m, float)[nearest]


def calibrate_camera(
    previous: CameraCalibration,
    centers_robot_m: FloatArray,
    spheres: list[SphereFinding],
    *,
    robot: str,
) -> CameraCalibrationResult:
    """The new ``CameraCalibration`` from the touched centres (robot frame) and the spheres the camera found."""
    if previous.robot != robot:
        raise CalibrationError(
            f"this camera calibration belongs to robot {previous.robot!r}, not {robot!r}; start from this robot's "
            "own record (calibrations do not carry over between arms)"
        )
    if len(spheres) < MIN_FIDUCIALS:
        raise CalibrationError(
            f"the camera sees {len(spheres)} fiducials; at least {MIN_FIDUCIALS} are needed: check they are in its "
            "view and not hidden by the arm"
        )
    a, b = match_fiducials(previous, centers_robot_m, np.stack([s.center_camera_m for s in spheres]))
    fit = register_points(a, b)
    if fit.residual_mm > MAX_FIT_RESIDUAL_MM:
        raise CalibrationError(
            f"the fiducials fit with an RMS of {fit.residual_mm:.1f} mm (limit {MAX_FIT_RESIDUAL_MM} mm): a fiducial "
            "moved or was touched off its top; calibrate again"
        )
    new = previous.with_transform(
        fit.T_robot_camera,
        residual_mm=fit.residual_mm,
        method=f"{fit.pairs} touched fiducial spheres, rigid fit (Kabsch), RMS {fit.residual_mm:.2f} mm",
    )
    return CameraCalibrationResult(new, previous, fit, tuple(spheres))
