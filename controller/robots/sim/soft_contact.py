"""Soft-tissue contact: a Kelvin–Voigt foundation under the probe face against a skin height field.

PyBullet's contact between the probe's box and a concave triangle mesh keeps four manifold points and replaces
them as the probe slides; a replaced point restarts from zero force, so the normal force drops by ~40 % for a
step every few millimetres of sweep. Soft tissue under an 80 × 15 mm probe is a distributed load, so the skin is
modelled as one: the face is sampled at a grid of points; each point below the skin pushes back along the local
skin normal with k_i δ + c_i δ̇ (clamped at zero: the skin only pushes) and drags with regularised Coulomb
friction μ f_i against its sliding velocity. k_i = k / N and c_i = c / N, so a face in full contact has the
phantom's stiffness k [N/m] and damping c [N·s/m]. The sum is applied to the probe as an external wrench, which
the F/T sensor then measures like any contact.

The height field is the phantom's ``skin_heightfield.npz`` (a regular grid in the patient frame); heights and
normals are interpolated bilinearly (normals from central differences at the grid nodes, so they vary
continuously). The arithmetic is a compiled kernel: it runs every physics step.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from controller.errors import ConfigError
from controller.robots.config import SkinMotion
from controller.types import FloatArray

FRICTION_SLIP_SPEED_M_S = 5e-4  # below this sliding speed friction ramps up (regularised Coulomb)


@dataclass(frozen=True)
class HeightField:
    x0_m: float
    dx_m: float
    y0_m: float
    dy_m: float
    z_m: FloatArray  # (ny, nx) heights in the patient frame
    normals: FloatArray  # (ny, nx, 3) unit outward normals at the nodes

    @classmethod
    def load(cls, path: Path) -> HeightField:
        data = np.load(path)
        x, y, z = np.asarray(data["x_m"], float), np.asarray(data["y_m"], float), np.asarray(data["z_m"], float)
        if z.shape != (y.size, x.size) or x.size < 3 or y.size < 3:
            raise ConfigError(f"{path}: z_m must be (ny, nx) = ({y.size}, {x.size}) with at least 3×3 nodes")
        dx, dy = float(x[1] - x[0]), float(y[1] - y[0])
        if not (np.allclose(np.diff(x), dx) and np.allclose(np.diff(y), dy)) or dx <= 0 or dy <= 0:
            raise ConfigError(f"{path}: x_m and y_m must be increasing and evenly spaced")
        gy, gx = np.gradient(z, dy, dx)
        normals = np.stack([-gx, -gy, np.ones_like(z)], axis=-1)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        return cls(float(x[0]), dx, float(y[0]), dy, np.ascontiguousarray(z), np.ascontiguousarray(normals))


@dataclass(frozen=True)
class SoftContactWrench:
    force_world_n: FloatArray  # (3,) on the probe
    moment_tip_world_nm: FloatArray  # (3,) about the tip
    normal_force_n: float  # sum of the points' normal forces (the witness of this contact)
    points_in_contact: int


def face_samples(face_x_m: float, face_y_m: float, nx: int = 9, ny: int = 3) -> FloatArray:
    """(N, 3) sample points on the probe face, tip frame (the face is the plane z = 0 centred on the tip)."""
    xs = (np.arange(nx) + 0.5) / nx * face_x_m - face_x_m / 2
    ys = (np.arange(ny) + 0.5) / ny * face_y_m - face_y_m / 2
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


class SoftSkinContact:
    def __init__(
        self,
        field: HeightField,
        T_world_patient: FloatArray,
        stiffness_n_m: float,
        damping_n_s_m: float,
        friction: float,
        samples_tip_m: FloatArray,
        motion: SkinMotion | None = None,
    ) -> None:
        if stiffness_n_m <= 0 or damping_n_s_m < 0 or friction < 0:
            raise ConfigError(
                f"soft skin stiffness={stiffness_n_m} N/m, damping={damping_n_s_m} N·s/m, friction={friction}: "
                "stiffness must be > 0, damping and friction >= 0"
            )
        self.field = field
        T = np.asarray(T_world_patient, float)
        self.R_wp = np.ascontiguousarray(T[:3, :3])
        self.p_wp_rest = T[:3, 3].copy()
        self.p_wp = np.ascontiguousarray(T[:3, 3])
        self.motion = None if motion is None or motion.is_still else motion
        n = samples_tip_m.shape[0]
        self.k_i, self.c_i, self.mu = stiffness_n_m / n, damping_n_s_m / n, friction
        self.samples = np.ascontiguousarray(samples_tip_m)
        self._out = np.zeros(8)

    def wrench(
        self,
        R_world_tip: FloatArray,
        p_world_tip: FloatArray,
        v_world: FloatArray,
        w_world: FloatArray,
        time_s: float = 0.0,
    ) -> SoftContactWrench:
        """The skin's push on the probe at ``time_s`` (the sim clock; it matters only for a moving skin)."""
        f = self.field
        if self.motion is not None:
            # The skin translates rigidly: its frame moves, and the contact sees the probe's velocity relative to it.
            self.p_wp[:] = self.p_wp_rest + self.R_wp @ self.motion.displacement_m(time_s)
            v_world = v_world - self.R_wp @ self.motion.velocity_m_s(time_s)
        _soft_contact(
            self.samples,
            R_world_tip,
            p_world_tip,
            v_world,
            w_world,
            self.R_wp,
            self.p_wp,
            f.x0_m,
            f.dx_m,
            f.y0_m,
            f.dy_m,
            f.z_m,
            f.normals,
            self.k_i,
            self.c_i,
            self.mu,
            FRICTION_SLIP_SPEED_M_S,
            self._out,
        )
        o = self._out
        return SoftContactWrench(o[0:3].copy(), o[3:6].copy(), float(o[6]), int(o[7]))


@numba.njit(cache=True)
def _soft_contact(
    samples: FloatArray,
    R: FloatArray,
    p: FloatArray,
    v: FloatArray,
    w: FloatArray,
    R_wp: FloatArray,
    p_wp: FloatArray,
    x0: float,
    dx: float,
    y0: float,
    dy: float,
    Z: FloatArray,
    N: FloatArray,
    k: float,
    c: float,
    mu: float,
    v_slip: float,
    out: FloatArray,
) -> None:
    # Scalars after the offset: the temporary arrays of np.cross and the sums cost more than the arithmetic.
    ny, nx = Z.shape
    for j in range(8):
        out[j] = 0.0
    for s in range(samples.shape[0]):
        r = R @ samples[s]  # offset from the tip, world axes: a matrix product, as before (scalars round differently)
        r0, r1, r2 = r[0], r[1], r[2]
        vw0 = v[0] + (w[1] * r2 - w[2] * r1)
        vw1 = v[1] + (w[2] * r0 - w[0] * r2)
        vw2 = v[2] + (w[0] * r1 - w[1] * r0)
        # Into the patient frame (R_wpᵀ (p + r − p_wp)).
        d0, d1, d2 = (p[0] + r0) - p_wp[0], (p[1] + r1) - p_wp[1], (p[2] + r2) - p_wp[2]
        xp = R_wp[0, 0] * d0 + R_wp[1, 0] * d1 + R_wp[2, 0] * d2
        yp = R_wp[0, 1] * d0 + R_wp[1, 1] * d1 + R_wp[2, 1] * d2
        zp = R_wp[0, 2] * d0 + R_wp[1, 2] * d1 + R_wp[2, 2] * d2
        fx = (xp - x0) / dx
        fy = (yp - y0) / dy
        if fx < 0.0 or fy < 0.0 or fx > nx - 1.000001 or fy > ny - 1.000001:
            continue  # off the skin patch
        ix, iy = int(fx), int(fy)
        tx, ty = fx - ix, fy - iy
        w00, w01, w10, w11 = (1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty
        h = w00 * Z[iy, ix] + w01 * Z[iy, ix + 1] + w10 * Z[iy + 1, ix] + w11 * Z[iy + 1, ix + 1]
        n0 = w00 * N[iy, ix, 0] + w01 * N[iy, ix + 1, 0] + w10 * N[iy + 1, ix, 0] + w11 * N[iy + 1, ix + 1, 0]
        n1 = w00 * N[iy, ix, 1] + w01 * N[iy, ix + 1, 1] + w10 * N[iy + 1, ix, 1] + w11 * N[iy + 1, ix + 1, 1]
        n2 = w00 * N[iy, ix, 2] + w01 * N[iy, ix + 1, 2] + w10 * N[iy + 1, ix, 2] + w11 * N[iy + 1, ix + 1, 2]
        norm = (n0 * n0 + n1 * n1 + n2 * n2) ** 0.5
        n0, n1, n2 = n0 / norm, n1 / norm, n2 / norm
        depth = (h - zp) * n2  # distance below the local tangent plane
        if depth <= 0.0:
            continue
        # Normal and velocity in world axes.
        nw0 = R_wp[0, 0] * n0 + R_wp[0, 1] * n1 + R_wp[0, 2] * n2
        nw1 = R_wp[1, 0] * n0 + R_wp[1, 1] * n1 + R_wp[1, 2] * n2
        nw2 = R_wp[2, 0] * n0 + R_wp[2, 1] * n1 + R_wp[2, 2] * n2
        v_n = vw0 * nw0 + vw1 * nw1 + vw2 * nw2  # > 0: moving out of the skin
        f_n = k * depth - c * v_n
        if f_n <= 0.0:
            continue
        vt0, vt1, vt2 = vw0 - v_n * nw0, vw1 - v_n * nw1, vw2 - v_n * nw2
        speed = (vt0 * vt0 + vt1 * vt1 + vt2 * vt2 + v_slip * v_slip) ** 0.5
        g = -mu * f_n / speed
        F0 = f_n * nw0 + g * vt0
        F1 = f_n * nw1 + g * vt1
        F2 = f_n * nw2 + g * vt2
        out[0] += F0
        out[1] += F1
        out[2] += F2
        out[3] += r1 * F2 - r2 * F1
        out[4] += r2 * F0 - r0 * F2
        out[5] += r0 * F1 - r1 * F0
        out[6] += f_n
        out[7] += 1.0
