"""The spinal column: where each vertebra sits and how it is turned, in the patient frame P.

Vertebra centres are stacked along an arc length ``s`` (0 at L5, growing cranially; body heights + discs).
Three angle profiles of ``s`` set the column's shape, each a smooth (half-cosine) interpolation between knots,
so every knot is a local extremum of its angle:

- ``alpha`` — coronal tilt, rotation about the patient's posterior axis (+z); positive lifts the vertebra's
  right side (its endplate's right end is cranial). A curve from ``lower`` to ``upper`` gets
  ``alpha(upper) - alpha(lower) = cobb_deg`` exactly, so the end vertebrae are the most tilted ones and the
  Cobb angle between their endplates is the spec's. Curves are chained caudal→cranial (shared end vertebrae
  keep one tilt); the spine returns to ``alpha = 0`` at L5 and T1 unless a curve ends there, which makes the
  compensatory curves a balanced spine has.
- ``beta`` — sagittal angle, rotation about +x; knots L5 = −lordosis/2, L1 = T12 = +lordosis/2,
  T2 = lordosis/2 − kyphosis.
- ``gamma`` — axial rotation about the vertebra's own cranial axis, a half-sine bump per curve peaking at
  mid-curve with ``apex_rotation_deg``; the body turns to the convex side, so the spinous process (posterior)
  turns to the concave side and the spinous processes deviate laterally less than the bodies.

A vertebra's orientation is ``R = Rz(alpha) @ Rx(beta) @ Ry(gamma)``. Because ``gamma`` is applied about the
vertebra's own axis and the endplate normal is ``R @ e_y = Rz(alpha) Rx(beta) e_y``, the line where an
endplate plane cuts the coronal plane makes exactly the angle ``alpha`` with patient x, whatever the
sagittal angle and axial rotation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from models.phantom.anatomy import LEVEL_NAMES, VertebraDimensions, dimensions
from models.phantom.shapes import rot_x, rot_y, rot_z
from models.phantom.spec import PhantomSpec


@dataclass(frozen=True)
class VertebraPose:
    """Where one vertebra's frame V sits in P: ``p_P = R @ p_V + centre_mm``."""

    level: str
    centre_mm: np.ndarray  # (3,)
    R: np.ndarray  # (3, 3)
    tilt_deg: float  # alpha
    sagittal_deg: float  # beta
    axial_rotation_deg: float  # gamma; positive turns the spinous process to the patient's right


def _smooth_knots(s: np.ndarray, knots: list[tuple[float, float]]) -> np.ndarray:
    """Half-cosine interpolation through (s, value) knots; constant outside; zero slope at each knot."""
    knots = sorted(knots)
    ks = np.array([k for k, _ in knots])
    vs = np.array([v for _, v in knots])
    out = np.interp(s, ks, vs)
    for (s0, v0), (s1, v1) in itertools.pairwise(knots):
        if s1 <= s0:
            continue
        inside = (s >= s0) & (s <= s1)
        u = (s[inside] - s0) / (s1 - s0)
        out[inside] = v0 + (v1 - v0) * (1.0 - np.cos(np.pi * u)) / 2.0
    return out


def level_dimensions(spec: PhantomSpec) -> dict[str, VertebraDimensions]:
    return {name: dimensions(name).scaled(spec.vertebra_scale) for name in LEVEL_NAMES}


def arc_positions_mm(dims: dict[str, VertebraDimensions]) -> dict[str, float]:
    """Arc length of each vertebra centre above the L5 centre [mm]."""
    s = {LEVEL_NAMES[-1]: 0.0}
    for upper, lower in zip(LEVEL_NAMES[-2::-1], LEVEL_NAMES[:0:-1], strict=True):
        du, dl = dims[upper], dims[lower]
        s[upper] = s[lower] + dl.body_height_mm / 2.0 + du.disc_below_mm + du.body_height_mm / 2.0
    return s


def _tilt_knots(spec: PhantomSpec, s: dict[str, float]) -> list[tuple[float, float]]:
    """Coronal-tilt knots [deg]; see the module docstring."""
    order = sorted(spec.curves, key=lambda c: -LEVEL_NAMES.index(c.lower))  # caudal first
    knots: dict[str, float] = {}
    for curve in order:
        start = knots.get(curve.lower, -curve.cobb_deg / 2.0)
        knots[curve.lower] = start
        knots[curve.upper] = start + curve.cobb_deg
    knots.setdefault(LEVEL_NAMES[-1], 0.0)
    knots.setdefault(LEVEL_NAMES[0], 0.0)
    return [(s[name], value) for name, value in knots.items()]


def column_poses(spec: PhantomSpec, dims: dict[str, VertebraDimensions]) -> dict[str, VertebraPose]:
    """Pose of every vertebra T1–L5 (the whole column is built; the phantom keeps its spec's levels).

    The centres are integrated along ``s`` from L5 with the tangent ``Rz(alpha) Rx(beta) e_y``; the
    translation that puts the L5 spinous-process tip at y = z = 0 and the L5 body on x = 0 is applied by
    the caller once the tips are known.
    """
    s_at = arc_positions_mm(dims)
    s_grid = np.arange(0.0, s_at[LEVEL_NAMES[0]] + 0.25, 0.25)
    names_s = np.array([s_at[n] for n in LEVEL_NAMES])

    alpha_knots = _tilt_knots(spec, s_at)
    lordosis, kyphosis = spec.lordosis_deg, spec.kyphosis_deg
    beta_knots = [
        (s_at["L5"], -lordosis / 2.0),
        (s_at["L1"], lordosis / 2.0),
        (s_at["T12"], lordosis / 2.0),
        (s_at["T2"], lordosis / 2.0 - kyphosis),
    ]

    def gamma(s: np.ndarray) -> np.ndarray:
        out = np.zeros_like(s)
        for curve in spec.curves:
            s0, s1 = s_at[curve.lower], s_at[curve.upper]
            u = np.clip((s - s0) / (s1 - s0), 0.0, 1.0)
            out += -np.sign(curve.cobb_deg) * curve.rotation_deg * np.sin(np.pi * u)
        return out

    alpha = np.radians(_smooth_knots(s_grid, alpha_knots))
    beta = np.radians(_smooth_knots(s_grid, beta_knots))
    tangent = np.stack([-np.sin(alpha) * np.cos(beta), np.cos(alpha) * np.cos(beta), np.sin(beta)], axis=1)
    steps = (tangent[1:] + tangent[:-1]) / 2.0 * np.diff(s_grid)[:, None]
    path = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])

    alpha_v = _smooth_knots(names_s, alpha_knots)
    beta_v = _smooth_knots(names_s, beta_knots)
    gamma_v = gamma(names_s)
    poses = {}
    for i, name in enumerate(LEVEL_NAMES):
        centre = np.array([np.interp(names_s[i], s_grid, path[:, k]) for k in range(3)])
        a, b, g = (np.radians(v[i]) for v in (alpha_v, beta_v, gamma_v))
        R = rot_z(a) @ rot_x(b) @ rot_y(g)
        poses[name] = VertebraPose(name, centre, R, float(alpha_v[i]), float(beta_v[i]), float(gamma_v[i]))
    return poses
