"""Vertebra dimensions per level, T1–L5, from published anthropometry.

Sources (adult means, rounded to the millimetre; levels between the tabulated ones are interpolated linearly):

- Panjabi MM, Takata K, Goel V, et al. *Thoracic human vertebrae: quantitative three-dimensional anatomy.*
  Spine 1991;16(8):888–901 — endplate width/depth, posterior body height, spinal canal depth/width,
  spinous-process length and inclination, transverse-process span (T1–T12).
- Panjabi MM, Goel V, Oxland T, et al. *Human lumbar vertebrae: quantitative three-dimensional anatomy.*
  Spine 1992;17(3):299–306 — the same quantities for L1–L5.
- Disc heights: Pooni JS, Hukins DWL, et al. *Comparison of the structure of human intervertebral discs in the
  cervical, thoracic and lumbar regions of the spine.* Surg Radiol Anat 1986;8:175–182 (thoracic ≈ 4–7 mm,
  lumbar ≈ 9–12 mm).

The spinous-process tip height/width and lamina height are not tabulated by Panjabi in this form; they are
typical textbook values (thoracic tips are small tubercles, lumbar tips broad plates) and are documented here
as modelling choices, not measurements. ``sp_length_mm`` is the lamina-junction-to-tip length (Panjabi's
spinous-process length less the lamina thickness), so the tip stands 20–30 mm behind the laminae as it does
in transverse sonograms.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from models.spine_levels import LEVEL_NAMES, LUMBAR, THORACIC  # the levels the phantom knows, T1 (0) … L5 (16)

__all__ = ["LEVEL_NAMES", "LUMBAR", "THORACIC"]


@dataclass(frozen=True)
class VertebraDimensions:
    """Sizes of one vertebra [mm, deg]; see the module docstring for the sources."""

    body_height_mm: float  # posterior vertebral-body height
    disc_below_mm: float  # height of the disc below this vertebra
    endplate_width_mm: float  # lateral
    endplate_depth_mm: float  # antero-posterior
    canal_depth_mm: float
    canal_width_mm: float
    sp_length_mm: float  # lamina junction -> spinous-process tip
    sp_inclination_deg: float  # SP axis below the transverse plane (0 = straight posterior)
    sp_tip_height_mm: float  # cranio-caudal size of the tip
    sp_tip_width_mm: float  # lateral size of the tip
    tp_span_mm: float  # transverse process tip to tip
    lamina_height_mm: float  # cranio-caudal
    lumbar_weight: float  # 0 = thoracic shape (posterior TPs, steep SP), 1 = lumbar shape

    def scaled(self, factor: float) -> VertebraDimensions:
        """All lengths times ``factor``; angles and the shape weight unchanged."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in values:
            if name.endswith("_mm"):
                values[name] *= factor
        return VertebraDimensions(**values)


# Tabulated levels (Panjabi 1991/1992 means, rounded). Columns follow VertebraDimensions.
_TABLE: dict[str, tuple[float, ...]] = {
    #      VBH   disc  EPW   EPD   SCD   SCW   SPL   incl  tipH  tipW  TPW   lamH  lumbar
    "T1": (14.0, 4.0, 26.0, 16.0, 15.0, 17.0, 48.0, 35.0, 8.0, 7.0, 74.0, 12.0, 0.0),
    "T4": (16.0, 4.5, 25.0, 21.0, 15.0, 15.0, 50.0, 55.0, 8.0, 7.0, 62.0, 12.0, 0.0),
    "T8": (18.0, 5.0, 30.0, 26.0, 15.0, 15.0, 46.0, 58.0, 8.0, 7.0, 56.0, 13.0, 0.0),
    "T11": (21.0, 6.5, 37.0, 30.0, 16.0, 17.0, 37.0, 30.0, 11.0, 8.0, 50.0, 14.0, 0.2),
    "T12": (22.0, 8.0, 40.0, 31.0, 17.0, 19.0, 33.0, 15.0, 14.0, 8.0, 48.0, 15.0, 0.6),
    "L1": (24.0, 9.5, 42.0, 33.0, 18.0, 22.0, 30.0, 8.0, 16.0, 9.0, 70.0, 16.0, 1.0),
    "L3": (26.0, 11.0, 47.0, 35.0, 17.0, 23.0, 29.0, 5.0, 17.0, 9.0, 86.0, 17.0, 1.0),
    "L5": (26.0, 12.0, 51.0, 35.0, 18.0, 25.0, 26.0, 12.0, 15.0, 9.0, 90.0, 17.0, 1.0),
}


def dimensions(level: str) -> VertebraDimensions:
    """Dimensions of ``level`` (one of ``LEVEL_NAMES``), interpolated between the tabulated levels."""
    index = LEVEL_NAMES.index(level)
    known = sorted((LEVEL_NAMES.index(name), row) for name, row in _TABLE.items())
    xs = np.array([k for k, _ in known], dtype=float)
    rows = np.array([row for _, row in known], dtype=float)
    values = [float(np.interp(index, xs, rows[:, j])) for j in range(rows.shape[1])]
    return VertebraDimensions(*values)


# --- ribs ------------------------------------------------------------------------------------------------------
#
# Sources (approximate adult values, rounded to what an ellipsoid chain can show — read as "of the order the papers
# report", not as their tabulated means; levels between the tabulated ones are interpolated linearly):
#
# - Kindig MW, Kent RW. *Characterization of the centroidal geometry of human ribs.* J Biomech Eng
#   2013;135(11):111007 — the rib's centroidal path: posterior angle 40–60 mm from the midline, rib 1 the
#   smallest arc, ribs 6–9 the widest; ribs 11–12 short (floating).
# - Mohr M, Abrams E, Engel C, Long WB, Bottlang M. *Geometry of human ribs pertinent to orthopedic chest-wall
#   reconstruction.* J Biomech 2007;40(6):1310–1317 — cross-section of the posterior shaft ≈ 10–14 mm
#   cranio-caudal × 5–7 mm thick.
# - Holcombe SA, Wang SC, Grotberg JB. *Modeling female and male rib geometry with logarithmic spirals.*
#   J Biomech 2016;49(13):2995–3003 — half chest breadth (the arc's lateral extent) ≈ 130–150 mm at ribs
#   6–9, its depth; the rib's slope caudally away from the spine.
#
# Modelling choices (not measurements): each rib is a chain of ellipsoids (head → tubercle → angle → an
# elliptic arc to its anterior end), in its own vertebra's frame so it follows the vertebra's position, tilt and
# axial rotation (the convex side's ribs swing posteriorly: the rib hump); costal cartilage (not bone) is left
# out; the arc's end angle is where the bony rib ends (0° = the posterior angle, 90° = the lateral-most point).


@dataclass(frozen=True)
class RibDimensions:
    """One rib [mm, deg]; see the comment above for the sources."""

    half_breadth_mm: float  # lateral extent of the arc from the midline
    half_depth_mm: float  # antero-posterior radius of the arc
    height_mm: float  # cranio-caudal size of the shaft
    thickness_mm: float  # antero-posterior size of the shaft (posteriorly)
    arc_end_deg: float  # where the bony rib ends along its arc
    descent_deg: float  # caudal slope of the shaft away from the spine


_RIB_TABLE: dict[str, tuple[float, ...]] = {
    #       W      D     h     t     end    descent
    "T1": (55.0, 30.0, 9.0, 5.0, 150.0, 5.0),
    "T2": (85.0, 45.0, 10.0, 6.0, 140.0, 10.0),
    "T4": (120.0, 65.0, 12.0, 6.0, 130.0, 15.0),
    "T7": (140.0, 78.0, 13.0, 6.0, 125.0, 18.0),
    "T10": (140.0, 78.0, 12.0, 6.0, 110.0, 20.0),
    "T11": (125.0, 70.0, 11.0, 6.0, 80.0, 20.0),
    "T12": (95.0, 55.0, 10.0, 5.0, 50.0, 20.0),
}


def rib_dimensions(level: str) -> RibDimensions:
    """Dimensions of the rib pair on thoracic ``level``, interpolated between the tabulated levels."""
    if level not in THORACIC:
        raise ValueError(f"ribs attach to thoracic levels only ({THORACIC[0]}–{THORACIC[-1]}), not {level}")
    index = LEVEL_NAMES.index(level)
    known = sorted((LEVEL_NAMES.index(name), row) for name, row in _RIB_TABLE.items())
    xs = np.array([k for k, _ in known], dtype=float)
    rows = np.array([row for _, row in known], dtype=float)
    return RibDimensions(*[float(np.interp(index, xs, rows[:, j])) for j in range(rows.shape[1])])


# --- sacrum and pelvis ---------------------------------------------------------------------------------------
#
# Sources: Standring S (ed.). *Gray's Anatomy*, 41st ed., 2016, ch. "Pelvic girdle" — sacral length ≈ 100–110 mm,
# S1 breadth across the alae ≈ 100–110 mm, tapering to the apex; Chakraverty R, Pynsent P, Isaacs K. *Which
# spinal levels are identified by palpation of the iliac crests and the posterior superior iliac spines?*
# J Anat 2007;210(2):232–236 — the intercristal line crosses L4–L5, the PSIS lie at S1–S2, ≈ 40–50 mm from the
# midline; intercristal breadth ≈ 250–290 mm (adult).
#
# Modelling choices: five sacral segments as flat ellipsoids with a median crest of small tubercles; each ilium a
# chain along its crest from the PSIS to the ASIS; the pelvis hangs from L5 (position and coronal tilt) with a
# fixed lumbosacral angle.


@dataclass(frozen=True)
class SacralSegment:
    height_mm: float  # along the sacrum's axis
    breadth_mm: float  # lateral (alae at S1)
    thickness_mm: float  # antero-posterior


SACRUM: tuple[SacralSegment, ...] = (
    SacralSegment(28.0, 100.0, 40.0),
    SacralSegment(24.0, 85.0, 30.0),
    SacralSegment(20.0, 65.0, 22.0),
    SacralSegment(15.0, 45.0, 16.0),
    SacralSegment(12.0, 30.0, 12.0),
)
# The sacrum's lean beyond L5's. Standing, the lumbosacral angle is ≈ 15–25°; this phantom's skin below L5 is
# only the back's surface continued (no buttocks), so a smaller lean keeps the sacrum's apex under it.
LUMBOSACRAL_ANGLE_DEG = 5.0
PSIS_LATERAL_MM = 42.0
INTERCRISTAL_HALF_BREADTH_MM = 135.0
ILIAC_CREST_SEMI_MM = (7.0, 9.0)  # across × cranio-caudal
