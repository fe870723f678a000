"""Where the back is, from a depth camera above the table: depth image → point cloud → fitted back surface.

A ``DepthCamera`` (the simulated one in ``controller.world``, or an Intel RealSense through ``pyrealsense2``)
gives depth images; ``DepthCameraSurface`` turns one into a point cloud in the robot frame through the camera's
extrinsic calibration and drops the points on the arm itself (a self-filter from the arm's kinematics);
``fit_back_surface`` fits a smooth height field z(x, y) in the scan frame S (scipy's smoothing spline on a
median-binned grid, holes filled by linear interpolation) whose heights and normals the guidance samples.

Frames: the camera's optical frame is x right, y down, z forward (pinhole: ``u = fx·x/z + cx``); the robot
frame is the arm's base (world). Depth is in metres along the optical axis; 0 or NaN marks a missing pixel.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from controller.errors import SurfaceError
from controller.sensing.calibration import CameraCalibration
from controller.types import FloatArray

MIN_POINTS_PER_CM2 = 0.5  # in the scan region; fewer means the camera does not see the back
ARM_CLEARANCE_M = 0.07  # points this close to the arm's links are the arm, not the patient
FIT_CELL_M = 0.005
MAX_FIT_RESIDUAL_MM = 3.0  # RMS of the fit over the cells; more means the cloud is not one smooth back


@dataclass(frozen=True)
class CameraIntrinsics:
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float


@dataclass(frozen=True)
class DepthFrame:
    """One depth image: ``depth_m`` (rows, columns) [m] along the optical axis, 0/NaN where the camera saw nothing."""

    depth_m: npt.NDArray[np.float32]
    intrinsics: CameraIntrinsics
    time_s: float
    camera: str


@runtime_checkable
class DepthCamera(Protocol):
    name: str

    def start(self) -> None: ...

    def capture(self) -> DepthFrame: ...

    def stop(self) -> None: ...


def deproject(frame: DepthFrame) -> FloatArray:
    """(N, 3) [m] points in the camera's optical frame of every valid pixel."""
    k = frame.intrinsics
    z = np.asarray(frame.depth_m, dtype=float)
    v, u = np.nonzero(np.isfinite(z) & (z > 0))
    d = z[v, u]
    return np.column_stack(((u - k.cx_px) * d / k.fx_px, (v - k.cy_px) * d / k.fy_px, d))


@dataclass(frozen=True)
class SurfaceMeasurement:
    """Points on the back in the robot frame, as the camera saw them (the arm's own points removed)."""

    points_world_m: FloatArray  # (N, 3)
    time_s: float
    camera: str
    pixels_valid: int
    pixels_on_arm: int


@runtime_checkable
class SurfaceSource(Protocol):
    def measure(self, arm_points_world_m: FloatArray) -> SurfaceMeasurement:
        """One measurement of the back; ``arm_points_world_m`` (K, 3) are points along the arm (joint origins to
        the probe tip, in order) so that the arm's own pixels are dropped."""


class DepthCameraSurface:
    """A depth camera and its extrinsic calibration as a ``SurfaceSource``; ``frames`` images are merged."""

    def __init__(self, camera: DepthCamera, calibration: CameraCalibration, frames: int = 3) -> None:
        self.camera, self.calibration, self.frames = camera, calibration, frames

    def measure(self, arm_points_world_m: FloatArray) -> SurfaceMeasurement:
        T = self.calibration.matrix
        clouds, valid, time_s = [], 0, 0.0
        self.camera.start()
        try:
            for _ in range(self.frames):
                frame = self.camera.capture()
                points = deproject(frame)
                valid += len(points)
                time_s = frame.time_s
                clouds.append(points @ T[:3, :3].T + T[:3, 3])
        finally:
            self.camera.stop()
        cloud = np.concatenate(clouds) if clouds else np.zeros((0, 3))
        keep = ~near_polyline(cloud, arm_points_world_m, ARM_CLEARANCE_M)
        return SurfaceMeasurement(cloud[keep], time_s, self.camera.name, valid, int(np.sum(~keep)))


def near_polyline(points: FloatArray, polyline: FloatArray, radius_m: float) -> npt.NDArray[np.bool_]:
    """Which ``points`` (N, 3) lie within ``radius_m`` of the polyline (K, 3) (capsules around its segments)."""
    near = np.zeros(len(points), dtype=bool)
    line = np.asarray(polyline, dtype=float)
    for a, b in itertools.pairwise(line):
        ab = b - a
        t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        closest = a + t[:, None] * ab
        near |= np.sum((points - closest) ** 2, axis=1) < radius_m**2
    return near


@dataclass(frozen=True)
class BackSurface:
    """The fitted back in the scan frame S: heights z(x, y) and outward normals, SI units (``SkinModel``)."""

    spline: object  # scipy.interpolate.RectBivariateSpline over (x, y)
    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]
    residual_rms_mm: float
    points: int

    def skin_height_m(self, x_m: FloatArray | float, y_m: FloatArray | float) -> FloatArray:
        x, y = np.broadcast_arrays(np.asarray(x_m, float), np.asarray(y_m, float))
        ev: Callable[..., FloatArray] = self.spline.ev  # type: ignore[attr-defined]
        return np.asarray(ev(x.ravel(), y.ravel())).reshape(x.shape)

    def skin_normal(self, x_m: FloatArray | float, y_m: FloatArray | float) -> FloatArray:
        x, y = np.broadcast_arrays(np.asarray(x_m, float), np.asarray(y_m, float))
        ev: Callable[..., FloatArray] = self.spline.ev  # type: ignore[attr-defined]
        gx = np.asarray(ev(x.ravel(), y.ravel(), dx=1))
        gy = np.asarray(ev(x.ravel(), y.ravel(), dy=1))
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n.reshape(*x.shape, 3)


def fit_back_surface(
    measurement: SurfaceMeasurement,
    T_world_scan: FloatArray,
    x_range_m: tuple[float, float],
    y_range_m: tuple[float, float],
    *,
    cell_m: float = FIT_CELL_M,
) -> BackSurface:
    """Fit the back over ``x_range_m`` × ``y_range_m`` of the scan frame; refuse when the camera did not see it."""
    from scipy.interpolate import RectBivariateSpline

    T_scan_world = np.linalg.inv(T_world_scan)
    p = measurement.points_world_m @ T_scan_world[:3, :3].T + T_scan_world[:3, 3]
    (x0, x1), (y0, y1) = x_range_m, y_range_m
    inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
    p = p[inside]
    area_cm2 = (x1 - x0) * (y1 - y0) * 1e4
    if len(p) < MIN_POINTS_PER_CM2 * area_cm2:
        raise SurfaceError(
            f"the depth camera ({measurement.camera}) sees {len(p)} points on the scan region "
            f"({area_cm2:.0f} cm²; at least {MIN_POINTS_PER_CM2 * area_cm2:.0f} needed): check that the patient lies "
            "in the camera's view and that nothing covers the back, then mark the region again"
        )
    xs = np.arange(x0, x1 + cell_m / 2, cell_m)
    ys = np.arange(y0, y1 + cell_m / 2, cell_m)
    ix = np.clip(np.rint((p[:, 0] - x0) / cell_m).astype(int), 0, len(xs) - 1)
    iy = np.clip(np.rint((p[:, 1] - y0) / cell_m).astype(int), 0, len(ys) - 1)
    cell = ix * len(ys) + iy
    order = np.lexsort((p[:, 2], cell))  # by cell, then by height within it
    cell, z = cell[order], p[order, 2]
    starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    counts = np.diff(np.r_[starts, len(cell)])
    medians = 0.5 * (z[starts + (counts - 1) // 2] + z[starts + counts // 2])
    filled = cell[starts]
    cx, cy = filled // len(ys), filled % len(ys)
    Z = np.full((len(xs), len(ys)), np.nan)
    Z[cx, cy] = medians
    Z = _fill_holes(Z)
    # Smoothing: the cells' medians scatter by ~0.5 mm (camera noise averaged over a cell).
    spline = RectBivariateSpline(xs, ys, Z, kx=3, ky=3, s=len(xs) * len(ys) * (0.5e-3) ** 2)
    residual = np.asarray(spline.ev(xs[cx], ys[cy])) - medians
    rms_mm = 1e3 * float(np.sqrt(np.mean(residual**2)))
    if rms_mm > MAX_FIT_RESIDUAL_MM:
        raise SurfaceError(
            f"the back surface does not fit the depth image (RMS {rms_mm:.1f} mm; at most {MAX_FIT_RESIDUAL_MM} mm): "
            "something other than the back is in the scan region, or the patient moved during the capture"
        )
    return BackSurface(spline, (x0, x1), (y0, y1), rms_mm, len(p))


def _fill_holes(Z: FloatArray, iterations: int = 300) -> FloatArray:
    """Cells the camera did not see (occluded by the arm, grazing flanks) filled smoothly from their neighbours:
    nearest seen value first, then relaxed towards the harmonic (Laplace) surface over the holes; seen cells stay."""
    from scipy.ndimage import distance_transform_edt

    holes = ~np.isfinite(Z)
    if not holes.any():
        return Z
    _, (ix, iy) = distance_transform_edt(holes, return_indices=True)
    filled = Z[ix, iy]
    for _ in range(iterations):
        padded = np.pad(filled, 1, mode="edge")
        mean = 0.25 * (padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:])
        filled[holes] = mean[holes]
    return filled
