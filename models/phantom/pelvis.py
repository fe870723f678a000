"""The sacrum and the iliac crests below L5, hung from the L5 vertebra.

Frame S: origin at the centre of the S1 endplate, y along the sacrum's axis (cranial), x to the patient's right,
z posterior. S sits below L5's body (its half height plus the L5–S1 disc along L5's axis), turned like L5 in the
coronal plane and leaning ``LUMBOSACRAL_ANGLE_DEG`` further in the sagittal one (the sacrum's caudal end goes
posterior). The sacrum is five flat segments with a median crest; each ilium is a chain along its crest from
the posterior superior iliac spine (PSIS, beside S2) up to the crest's top (at the L4–L5 level, Tuffier's line)
and round to the anterior superior iliac spine. Sizes: :mod:`models.phantom.anatomy`.
"""

from __future__ import annotations

import itertools

import numpy as np

from models.phantom.anatomy import (
    ILIAC_CREST_SEMI_MM,
    INTERCRISTAL_HALF_BREADTH_MM,
    LUMBOSACRAL_ANGLE_DEG,
    PSIS_LATERAL_MM,
    SACRUM,
    VertebraDimensions,
)
from models.phantom.shapes import Ellipsoid, rot_x
from models.phantom.vertebra import segment


def sacrum_frame_in_l5(l5: VertebraDimensions) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of frame S in L5's frame V: ``p_V = R @ p_S + t``."""
    t = np.array([0.0, -(l5.body_height_mm / 2.0 + l5.disc_below_mm), 0.0])
    return rot_x(-np.radians(LUMBOSACRAL_ANGLE_DEG)), t


def build_pelvis(l5: VertebraDimensions) -> tuple[Ellipsoid, ...]:
    """Sacrum (parts ``sacrum``, ``sacral_crest``) and ilia (``iliac_crest``) in L5's frame V [mm]."""
    R, t = sacrum_frame_in_l5(l5)
    z_dorsal = l5.endplate_depth_mm / 2.0 + 12.0  # the sacrum's dorsal surface: behind a small sacral canal
    parts: list[Ellipsoid] = []
    y = 0.0
    y_of: list[float] = []
    for i, s in enumerate(SACRUM):
        centre = np.array([0.0, y - s.height_mm / 2.0, z_dorsal - s.thickness_mm / 2.0])
        y_of.append(centre[1])
        parts.append(
            Ellipsoid(
                f"S{i + 1}", "sacrum", centre, np.eye(3), np.array([s.breadth_mm, s.height_mm, s.thickness_mm]) / 2.0
            )
        )
        if i < 4:  # the median sacral crest's tubercles (S1–S4)
            parts.append(
                Ellipsoid(
                    f"S{i + 1}",
                    "sacral_crest",
                    np.array([0.0, centre[1], z_dorsal + 1.5]),
                    np.eye(3),
                    np.array([4.0, s.height_mm / 3.0, 4.0]),
                )
            )
        y -= s.height_mm
    sacrum = [p.transformed(R, t) for p in parts]
    # The ilia in L5's frame: the sacroiliac joint and the PSIS beside S1/S2, the crest's top at the L4–L5 disc.
    s1 = R @ np.array([0.0, y_of[0], z_dorsal]) + t
    s2 = R @ np.array([0.0, y_of[1], z_dorsal]) + t
    top_y = l5.body_height_mm / 2.0 + 4.0
    z_back = l5.endplate_depth_mm / 2.0 + 12.0
    w = INTERCRISTAL_HALF_BREADTH_MM
    ilia: list[Ellipsoid] = []
    for side in (-1.0, 1.0):
        crest = np.array(
            [
                [side * 50.0, s1[1], s1[2] - 14.0],  # sacroiliac joint
                [side * PSIS_LATERAL_MM, s2[1], s2[2] + 4.0],  # PSIS
                [side * 62.0, s1[1] + 14.0, s1[2] + 2.0],
                [side * 92.0, top_y - 12.0, z_back - 12.0],
                [side * (w - 15.0), top_y, z_back - 40.0],  # the crest's top
                [side * w, top_y - 20.0, z_back - 80.0],
                [side * (w - 10.0), s1[1], z_back - 130.0],  # ASIS
            ]
        )
        a, c = ILIAC_CREST_SEMI_MM
        ilia += [segment("pelvis", "iliac_crest", p, q, a, c) for p, q in itertools.pairwise(crest)]
    return (*sacrum, *ilia)
