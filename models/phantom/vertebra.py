"""One vertebra as a handful of ellipsoids in its own frame V.

Frame V: origin at the vertebral-body centre, x to the patient's right, y cranial (the endplate normal),
z posterior (towards the spinous process). The body's endplates are parallel (no wedging), so both endplates
of a vertebra have the same tilt. Parts: body, spinous-process shaft and tip, two laminae, two articular
pillars (superior + inferior facets, long enough to touch the neighbours' so the pillar is continuous), two
transverse processes (posterior-pointing in the thorax, anterior and longer in the lumbar spine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.phantom.anatomy import VertebraDimensions
from models.phantom.shapes import Ellipsoid, frame_from_axis

_EY = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class VertebraLocal:
    """Parts of one vertebra in frame V [mm] plus the spinous-process tip point."""

    parts: tuple[Ellipsoid, ...]
    sp_tip_mm: np.ndarray  # (3,) in V


def segment(level: str, part: str, a: np.ndarray, b: np.ndarray, thick_mm: float, height_mm: float) -> Ellipsoid:
    """An ellipsoid spanning segment a->b (overlapping its ends by 2 mm), ``thick`` across, ``height`` along y."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    axes = frame_from_axis(axis, _EY)
    return Ellipsoid(level, part, (a + b) / 2.0, axes, np.array([thick_mm, height_mm, length / 2.0 + 2.0]))


def build_vertebra(level: str, d: VertebraDimensions) -> VertebraLocal:
    """The parts of ``level`` with dimensions ``d``, in frame V."""
    z_post = d.endplate_depth_mm / 2.0
    z_canal_back = z_post + d.canal_depth_mm
    parts = [
        Ellipsoid(
            level,
            "body",
            np.zeros(3),
            np.eye(3),
            np.array([d.endplate_width_mm, d.body_height_mm, d.endplate_depth_mm]) / 2.0,
        )
    ]

    base = np.array([0.0, 0.1 * d.body_height_mm, z_canal_back])
    incl = np.radians(d.sp_inclination_deg)
    u = np.array([0.0, -np.sin(incl), np.cos(incl)])
    tip = base + d.sp_length_mm * u
    sp_axes = frame_from_axis(u, _EY)
    shaft_len = d.sp_length_mm / 2.0
    parts.append(
        Ellipsoid(
            level,
            "sp_shaft",
            base + (shaft_len - 2.0) * u,
            sp_axes,
            np.array([0.32 * d.sp_tip_width_mm, 0.4 * d.sp_tip_height_mm, shaft_len]),
        )
    )
    parts.append(
        Ellipsoid(
            level, "sp_tip", tip - 4.0 * u, sp_axes, np.array([d.sp_tip_width_mm / 2.0, d.sp_tip_height_mm / 2.0, 4.0])
        )
    )

    pillar_half_height = d.body_height_mm / 2.0 + d.disc_below_mm / 2.0 + 1.5
    for side in (-1.0, 1.0):
        facet = np.array([side * (d.canal_width_mm / 2.0 + 4.0), 0.0, z_canal_back - 2.0])
        parts.append(Ellipsoid(level, "facet", facet, np.eye(3), np.array([5.0, pillar_half_height, 5.5])))
        lamina_from = base + np.array([0.0, 0.0, 1.0])
        parts.append(segment(level, "lamina", lamina_from, facet, 2.5, d.lamina_height_mm / 2.0))
        tp = transverse_process(d, side)
        parts.append(segment(level, "transverse", tp.root_mm, tp.tip_mm, tp.thickness_mm, 5.0))
    return VertebraLocal(tuple(parts), tip)


@dataclass(frozen=True)
class TransverseProcess:
    """One transverse process in frame V [mm] (the ribs' costotransverse joints sit at its tip)."""

    root_mm: np.ndarray  # (3,)
    tip_mm: np.ndarray  # (3,)
    thickness_mm: float  # semi-axis across the process


def transverse_process(d: VertebraDimensions, side: float) -> TransverseProcess:
    """The transverse process on ``side`` (+1 right, -1 left): posterior-pointing in the thorax, anterior and
    longer in the lumbar spine (blended by ``lumbar_weight``)."""
    lum = d.lumbar_weight
    z_post = d.endplate_depth_mm / 2.0
    z_canal_back = z_post + d.canal_depth_mm
    z_tp = (1.0 - lum) * (z_canal_back - 2.0) + lum * (z_post + 6.0)
    tp_back = (1.0 - lum) * 10.0
    root = np.array([side * (d.canal_width_mm / 2.0 + 4.0), 0.0, z_tp])
    tip = np.array([side * d.tp_span_mm / 2.0, 2.0, z_tp + tp_back])
    return TransverseProcess(root, tip, (1.0 - lum) * 5.0 + lum * 3.5)
