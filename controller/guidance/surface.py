"""Orientation reference from the skin: the probe normal to the back, its y axis along the spine (cranial).

In simulation the back surface is the phantom's skin model; on the real system it would come from a surface
scan of the patient (depth camera) registered to the robot. Frames: patient P (x right, y cranial, z posterior)
placed in the world by ``T_world_patient``; the probe frame E has z into the patient, y cranial, x = y × z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np

from controller.types import FloatArray


class SkinModel(Protocol):
    """What guidance needs of a back surface (``models.phantom.Phantom`` provides it), in frame P, SI."""

    def skin_height_m(self, x_m: FloatArray | float, y_m: FloatArray | float) -> FloatArray: ...

    def skin_normal(self, x_m: FloatArray | float, y_m: FloatArray | float) -> FloatArray: ...


@dataclass(frozen=True)
class SurfaceFrame:
    """A probe pose on the skin: position on the surface and orientation normal to it, world frame."""

    p_world_m: FloatArray  # (3,)
    R_world_probe: FloatArray  # (3, 3)

    @property
    def normal_world(self) -> FloatArray:
        """Outward skin normal (−z of the probe)."""
        return -self.R_world_probe[:, 2]

    @property
    def cranial_world(self) -> FloatArray:
        """Unit tangent along the spine (the probe's y axis): the sweep direction."""
        return self.R_world_probe[:, 1]


class SurfaceModel:
    """The skin as the controller uses it, 1 kHz: heights and normals of ``skin`` sampled once on a fine grid
    (``grid_mm``, default 1 mm) over ``x_range_m`` × ``y_range_m``, then interpolated bilinearly by a compiled
    kernel (a few µs a tick, against ~250 µs for the phantom's analytic functions). Outside the grid the
    analytic model is used."""

    def __init__(
        self,
        skin: SkinModel,
        T_world_patient: FloatArray,
        x_range_m: tuple[float, float] = (-0.08, 0.08),
        y_range_m: tuple[float, float] | None = None,
        grid_mm: float = 1.0,
    ) -> None:
        self.skin = skin
        self.T_world_patient = np.asarray(T_world_patient, dtype=float)
        self.R_wp = np.ascontiguousarray(self.T_world_patient[:3, :3])
        self.p_wp = np.ascontiguousarray(self.T_world_patient[:3, 3])
        self.T_patient_world = np.linalg.inv(self.T_world_patient)
        self._grid: tuple[float, float, float, FloatArray, FloatArray] | None = None
        if y_range_m is not None:
            step = grid_mm / 1e3
            xs = np.arange(x_range_m[0], x_range_m[1] + step / 2, step)
            ys = np.arange(y_range_m[0], y_range_m[1] + step / 2, step)
            X, Y = np.meshgrid(xs, ys)
            Z = np.asarray(skin.skin_height_m(X, Y), dtype=float)
            N = np.asarray(skin.skin_normal(X.ravel(), Y.ravel()), dtype=float).reshape(*X.shape, 3)
            self._grid = (float(xs[0]), float(ys[0]), step, np.ascontiguousarray(Z), np.ascontiguousarray(N))

    def frame_at(self, x_m: float, y_m: float) -> SurfaceFrame:
        """The probe pose on the skin above patient coordinates (x, y)."""
        p, R = np.empty(3), np.empty((3, 3))
        if self._grid is not None:
            x0, y0, step, Z, N = self._grid
            if _grid_frame(x_m, y_m, x0, y0, step, Z, N, self.R_wp, self.p_wp, p, R):
                return SurfaceFrame(p, R)
        z = float(np.asarray(self.skin.skin_height_m(x_m, y_m)).reshape(-1)[0])
        n = np.asarray(self.skin.skin_normal(np.array([x_m]), np.array([y_m])), dtype=float).reshape(-1)[:3]
        _frame_from_normal(x_m, y_m, z, n, self.R_wp, self.p_wp, p, R)
        return SurfaceFrame(p, R)

    def to_patient(self, T_world_probe: FloatArray) -> FloatArray:
        """(4, 4) T_patient_probe."""
        return self.T_patient_world @ T_world_probe

    def patient_point_m(self, p_world_m: FloatArray) -> FloatArray:
        return self.T_patient_world[:3, :3] @ p_world_m + self.T_patient_world[:3, 3]


@numba.njit(cache=True)
def _frame_from_normal(
    x: float,
    y: float,
    z: float,
    n: FloatArray,
    R_wp: FloatArray,
    p_wp: FloatArray,
    p_out: FloatArray,
    R_out: FloatArray,
) -> None:
    """Probe frame on the skin (patient frame): z_E = −n, y_E = cranial projected on the tangent plane, x_E = y_E × z_E;
    then into the world."""
    norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) ** 0.5
    zx, zy, zz = -n[0] / norm, -n[1] / norm, -n[2] / norm
    yx, yy, yz = -zy * zx, 1.0 - zy * zy, -zy * zz
    ny = (yx * yx + yy * yy + yz * yz) ** 0.5
    yx, yy, yz = yx / ny, yy / ny, yz / ny
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    for i in range(3):
        R_out[i, 0] = R_wp[i, 0] * xx + R_wp[i, 1] * xy + R_wp[i, 2] * xz
        R_out[i, 1] = R_wp[i, 0] * yx + R_wp[i, 1] * yy + R_wp[i, 2] * yz
        R_out[i, 2] = R_wp[i, 0] * zx + R_wp[i, 1] * zy + R_wp[i, 2] * zz
        p_out[i] = R_wp[i, 0] * x + R_wp[i, 1] * y + R_wp[i, 2] * z + p_wp[i]


@numba.njit(cache=True)
def _grid_frame(
    x: float,
    y: float,
    x0: float,
    y0: float,
    step: float,
    Z: FloatArray,
    N: FloatArray,
    R_wp: FloatArray,
    p_wp: FloatArray,
    p_out: FloatArray,
    R_out: FloatArray,
) -> bool:
    ny, nx = Z.shape
    fx, fy = (x - x0) / step, (y - y0) / step
    if fx < 0.0 or fy < 0.0 or fx > nx - 1.000001 or fy > ny - 1.000001:
        return False
    ix, iy = int(fx), int(fy)
    tx, ty = fx - ix, fy - iy
    w00, w01, w10, w11 = (1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty
    z = w00 * Z[iy, ix] + w01 * Z[iy, ix + 1] + w10 * Z[iy + 1, ix] + w11 * Z[iy + 1, ix + 1]
    n = np.empty(3)
    for k in range(3):
        n[k] = w00 * N[iy, ix, k] + w01 * N[iy, ix + 1, k] + w10 * N[iy + 1, ix, k] + w11 * N[iy + 1, ix + 1, k]
    _frame_from_normal(x, y, z, n, R_wp, p_wp, p_out, R_out)
    return True
