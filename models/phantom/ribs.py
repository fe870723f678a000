"""Ribs: a pair on each thoracic vertebra, built in that vertebra's frame V so they follow it.

Each rib is a chain of ellipsoids along its centroidal path (Kindig & Kent 2013): the **head** at the
costovertebral joint (the postero-lateral corner of the body, its upper half, where the rib meets the disc
above), the **neck** to the **tubercle** on the anterior face of the transverse-process tip (the
costotransverse joint), a short run laterally and slightly posteriorly to the rib's **angle** (its most posterior
point), then an elliptic arc laterally and anteriorly to where the bony rib ends, sloping caudally as it goes.
Between two ribs the intercostal space is open, so a paramedian beam passes between them. Sizes:
:func:`models.phantom.anatomy.rib_dimensions`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from models.phantom.anatomy import RibDimensions, VertebraDimensions
from models.phantom.shapes import Ellipsoid
from models.phantom.vertebra import segment, transverse_process

_SEGMENT_MM = 15.0  # length of one ellipsoid of the arc
_ANGLE_LATERAL_MM = 22.0  # tubercle -> angle, laterally (Kindig & Kent: angle 40–60 mm from the midline)


@dataclass(frozen=True)
class RibLocal:
    """One rib in its vertebra's frame V [mm]: the ellipsoids and its landmarks."""

    side: float  # +1 right, -1 left
    parts: tuple[Ellipsoid, ...]
    head_mm: np.ndarray  # (3,) costovertebral joint
    tubercle_mm: np.ndarray  # (3,) costotransverse joint
    angle_mm: np.ndarray  # (3,) the rib's most posterior point


def rib_path_mm(d: VertebraDimensions, r: RibDimensions, side: float) -> np.ndarray:
    """(N, 3) points of the rib's centroidal path in frame V, head first."""
    # The head: on the body's surface at its postero-lateral corner, in its upper half (by the disc above).
    semi = np.array([d.endplate_width_mm, d.body_height_mm, d.endplate_depth_mm]) / 2.0
    toward = np.array([side * 0.7, 0.5, 0.5])
    head = semi * toward / np.linalg.norm(toward)
    tp = transverse_process(d, side)
    tubercle = tp.tip_mm - np.array([0.0, 0.0, tp.thickness_mm + r.thickness_mm / 2.0])
    x_angle = abs(tubercle[0]) + _ANGLE_LATERAL_MM
    z_angle = tubercle[2] + 2.0
    lateral_mm = max(r.half_breadth_mm - x_angle, 15.0)
    # The arc: an ellipse quadrant from the angle (phi = 0) past the lateral-most point (phi = 90°).
    end = np.radians(r.arc_end_deg)
    arc_len = end * (lateral_mm + r.half_depth_mm) / 2.0  # ≈ the ellipse's arc length
    phi = np.linspace(0.0, end, max(2, int(np.ceil(arc_len / _SEGMENT_MM)) + 1))
    arc = np.column_stack(
        [
            side * (x_angle + lateral_mm * np.sin(phi)),
            np.zeros_like(phi),
            z_angle - r.half_depth_mm + r.half_depth_mm * np.cos(phi),
        ]
    )
    path = np.vstack([head, tubercle, arc])
    path[2:, 1] = tubercle[1] - 4.0  # the angle sits a little below the tubercle
    run = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[2:, [0, 2]], axis=0), axis=1))])
    path[2:, 1] -= np.tan(np.radians(r.descent_deg)) * run
    return path


def build_ribs(level: str, d: VertebraDimensions, r: RibDimensions) -> tuple[RibLocal, RibLocal]:
    """The left and right rib of thoracic ``level`` in its frame V."""
    ribs = []
    for side in (-1.0, 1.0):
        path = rib_path_mm(d, r, side)
        parts = tuple(
            segment(level, "rib", a, b, r.thickness_mm / 2.0, r.height_mm / 2.0) for a, b in itertools.pairwise(path)
        )
        ribs.append(RibLocal(side, parts, path[0], path[1], path[2]))
    return ribs[0], ribs[1]
