"""The back's skin: a smooth height field z = skin(x, y) in the patient frame P.

Along the midline the skin runs at ``tissue_depth_mm`` above the spinous-process tips (a monotone cubic through
the tips, so it follows both the scoliotic and the sagittal curve). Across the back, with ``u = x - x_mid(y)``::

    z = z_mid(y) + groove · (1 - exp(-(u / w)²)) - u² / (2 R) + rib(y, u)

- the midline groove between the paraspinal muscles (``groove`` 1–6 mm, shallower as BMI rises),
- the torso's transverse curvature (radius ``R`` 120–300 mm, flatter as BMI rises),
- a rib hump on the convex side over thoracic levels, proportional to the local axial rotation.

It is a height field (one z per (x, y)) because the patient lies prone under a probe coming from above;
:meth:`SkinSurface.grid` samples it on a regular grid for the triangle mesh / PyBullet heightfield.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator


@dataclass(frozen=True)
class SkinSurface:
    """The skin height field; lengths in mm unless a name says ``_m``. C1-smooth (monotone cubics along y)."""

    x_mid: PchipInterpolator  # midline x(y) over the tips' y range (constant beyond)
    z_mid: PchipInterpolator  # midline z(y)
    rib_slope: PchipInterpolator  # dz/du of the rib hump at small u [-]
    y_range_mm: tuple[float, float]
    groove_mm: float
    groove_width_mm: float
    radius_mm: float

    @classmethod
    def over_tips(
        cls, tips_mm: np.ndarray, rotation_deg: np.ndarray, thoracic: np.ndarray, tissue_depth_mm: float, bmi: float
    ) -> SkinSurface:
        """Skin over spinous-process tips (N, 3) whose vertebrae have axial rotation (N,) [deg]."""
        order = np.argsort(tips_mm[:, 1])
        y, x, z = tips_mm[order, 1], tips_mm[order, 0], tips_mm[order, 2] + tissue_depth_mm
        rib = -0.5 * np.sin(np.radians(rotation_deg[order])) * thoracic[order]
        return cls(
            x_mid=PchipInterpolator(y, x),
            z_mid=PchipInterpolator(y, z),
            rib_slope=PchipInterpolator(y, rib),
            y_range_mm=(float(y[0]), float(y[-1])),
            groove_mm=float(np.clip(5.0 - 0.25 * (bmi - 20.0), 1.0, 6.0)),
            groove_width_mm=22.0,
            radius_mm=float(np.clip(160.0 + 6.0 * (bmi - 21.0), 120.0, 300.0)),
        )

    # Beyond the end tips the midline curves continue with their end slope, decaying over this length, so that the
    # skin stays C1 there (a clamped, constant continuation put a slope kink of up to ~20° at the L5 and T1 tips,
    # which a probe sliding across feels as a crease).
    _END_DECAY_MM = 20.0

    def _extended(self, f: PchipInterpolator, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(value, d/dy) of a midline curve, C1-extended beyond its end points with a decaying slope."""
        y0, y1 = self.y_range_mm
        L = self._END_DECAY_MM
        yc = np.clip(y_mm, y0, y1)
        value, slope = f(yc), f(yc, 1)
        beyond = y_mm - yc  # < 0 below the range, > 0 above
        decay = np.exp(-np.abs(beyond) / L)
        return value + slope * np.sign(beyond) * L * (1.0 - decay), slope * decay

    def _clamped(self, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y0, y1 = self.y_range_mm
        return np.clip(y_mm, y0, y1), ((y_mm >= y0) & (y_mm <= y1)).astype(float)

    def midline_mm(self, y_mm: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(x_mid, z_mid) of the skin's midline at ``y_mm`` (continued smoothly beyond the end tips)."""
        y = np.asarray(y_mm, dtype=float)
        return self._extended(self.x_mid, y)[0], self._extended(self.z_mid, y)[0]

    def _terms(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(z, dz/dx, dz/dy) at (x, y) [mm]."""
        x_mid, dx_mid = self._extended(self.x_mid, y)
        z_mid, dz_mid = self._extended(self.z_mid, y)
        r, dr = self._extended(self.rib_slope, y)
        u = x - x_mid
        w, g, R = self.groove_width_mm, self.groove_mm, self.radius_mm
        gauss = np.exp(-((u / w) ** 2))
        env = np.exp(-((u / 90.0) ** 2))
        z = z_mid + g * (1.0 - gauss) - u**2 / (2.0 * R) + r * u * env
        dzdu = g * 2.0 * u / w**2 * gauss - u / R + r * env * (1.0 - 2.0 * u**2 / 90.0**2)
        dzdy = dz_mid - dx_mid * dzdu + dr * u * env
        return z, dzdu, dzdy

    def height_mm(self, x_mm: np.ndarray | float, y_mm: np.ndarray | float) -> np.ndarray:
        """Skin z [mm] at (x, y) [mm]; broadcasts like numpy."""
        x, y = np.broadcast_arrays(np.asarray(x_mm, dtype=float), np.asarray(y_mm, dtype=float))
        return self._terms(x, y)[0]

    def normal(self, x_mm: np.ndarray | float, y_mm: np.ndarray | float) -> np.ndarray:
        """(..., 3) unit outward (posterior-pointing) normal at (x, y) [mm], from the analytic gradient."""
        x, y = np.broadcast_arrays(np.asarray(x_mm, dtype=float), np.asarray(y_mm, dtype=float))
        _, dzdx, dzdy = self._terms(x, y)
        n = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def grid(
        self, half_width_mm: float = 120.0, step_x_mm: float = 4.0, step_y_mm: float = 5.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Regular samples (xs (nx,), ys (ny,), z (ny, nx)) [mm] covering the back."""
        xs = np.arange(-half_width_mm, half_width_mm + 1e-9, step_x_mm)
        ys = np.arange(self.y_range_mm[0] - 60.0, self.y_range_mm[1] + 60.0 + 1e-9, step_y_mm)
        X, Y = np.meshgrid(xs, ys)
        return xs, ys, self.height_mm(X, Y)


def grid_triangles(nx: int, ny: int) -> np.ndarray:
    """(2 (nx-1)(ny-1), 3) vertex indices of a row-major (ny, nx) grid, counter-clockwise seen from +z."""
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    a = (j * nx + i).ravel()
    b, c, d = a + 1, a + nx, a + nx + 1
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def write_obj(path: str, vertices: np.ndarray, faces: np.ndarray, header: str) -> None:
    """Write a triangle mesh as Wavefront OBJ (1-based indices)."""
    lines = [f"# {line}" for line in header.splitlines()]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
