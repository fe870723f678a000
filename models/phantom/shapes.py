"""Bone primitives: oriented ellipsoids, the one solid the phantom's vertebrae are built from.

An ellipsoid is the set of points p with ``|A (p - centre)| <= 1``, ``A = diag(1/semi) @ axes.T``; ray and plane
intersections with it are closed-form, which is what makes the ultrasound simulator fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Ellipsoid:
    """One bone part in the patient frame P [mm].

    ``axes`` (3, 3): columns are the principal directions (orthonormal, in P); ``semi_mm`` (3,): semi-axis
    lengths along those columns; ``part``: body, sp_shaft, sp_tip, lamina, facet, transverse.
    """

    level: str
    part: str
    centre_mm: np.ndarray
    axes: np.ndarray
    semi_mm: np.ndarray

    @property
    def A_per_mm(self) -> np.ndarray:
        """(3, 3) [1/mm]: maps ``p - centre`` to unit-sphere coordinates."""
        return np.diag(1.0 / self.semi_mm) @ self.axes.T

    @property
    def radius_mm(self) -> float:
        """Radius of the bounding sphere [mm]."""
        return float(np.max(self.semi_mm))

    def transformed(self, R: np.ndarray, t_mm: np.ndarray) -> Ellipsoid:
        """The same ellipsoid after ``p -> R p + t`` (from a local frame to P)."""
        return Ellipsoid(self.level, self.part, R @ self.centre_mm + t_mm, R @ self.axes, self.semi_mm)

    def contains(self, points_mm: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 3) points lie inside."""
        u = (points_mm - self.centre_mm) @ self.A_per_mm.T
        return np.einsum("ij,ij->i", u, u) <= 1.0


def frame_from_axis(axis: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose third column is ``axis`` and whose second column is ``up`` made orthogonal to it."""
    z = axis / np.linalg.norm(axis)
    y = up - np.dot(up, z) * z
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
