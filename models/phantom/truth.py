"""Ground truth measured from the generated geometry (schema ``sonospine.truth/1``).

Angles are measured the way a radiologist would on a coronal (AP) view:

- **endplate tilt** of a vertebra: the angle between patient +x and the line where its endplate plane cuts
  the coronal (x–y) plane, positive when the endplate's right end is cranial. It is computed from the body
  ellipsoid's axes (the generated solid), not copied from the spec.
- **cobb_deg** of a curve: ``upper_endplate_tilt(upper) - lower_endplate_tilt(lower)``; positive = convex to
  the patient's right.
- **spa_deg** (spinous-process angle) of a curve: the same difference for the spinous-process line, whose
  tilt at a level is that of the line perpendicular to the chord from the tip of the level below to the tip
  of the level above (one-sided at the ends of the phantom's levels), projected on the coronal plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

TRUTH_SCHEMA = "sonospine.truth/1"
_EZ = np.array([0.0, 0.0, 1.0])


def coronal_tilt_deg(endplate_normal: np.ndarray) -> float:
    """Tilt [deg] of the line where the plane with this normal cuts the coronal plane (right end up = +)."""
    line = np.cross(endplate_normal, _EZ)
    if line[0] < 0:
        line = -line
    return float(np.degrees(np.arctan2(line[1], line[0])))


def chord_tilt_deg(lower_mm: np.ndarray, upper_mm: np.ndarray) -> float:
    """Tilt [deg] of the normal line to the coronal chord lower -> upper, same sign convention as endplates."""
    dx, dy = upper_mm[0] - lower_mm[0], upper_mm[1] - lower_mm[1]
    return float(np.degrees(np.arctan2(-dx, dy)))


@dataclass(frozen=True)
class LevelTruth:
    name: str
    sp_tip_mm: np.ndarray  # (3,) in P
    body_centre_mm: np.ndarray  # (3,) in P
    upper_endplate_tilt_deg: float
    lower_endplate_tilt_deg: float
    axial_rotation_deg: float  # about the vertebra's cranial axis; + turns the spinous process to the right
    sagittal_deg: float  # + leans the vertebra's cranial axis posteriorly


@dataclass(frozen=True)
class CurveTruth:
    upper: str
    lower: str
    cobb_deg: float
    spa_deg: float


@dataclass(frozen=True)
class Truth:
    """What the phantom really is; ``to_json`` gives the ``sonospine.truth/1`` document."""

    name: str
    levels: tuple[LevelTruth, ...]  # cranial to caudal
    curves: tuple[CurveTruth, ...]
    extras: dict[str, Any]

    def level(self, name: str) -> LevelTruth:
        return next(lv for lv in self.levels if lv.name == name)

    def to_json(self) -> dict[str, Any]:
        def r(v: float) -> float:
            return round(float(v), 4)

        return {
            "schema": TRUTH_SCHEMA,
            "phantom": self.name,
            "frame": (
                "patient frame P, lengths in mm: origin on the midline at the L5 spinous-process tip, "
                "x to the patient's right, y cranial, z posterior (out of the back); patient prone"
            ),
            "levels": [
                {
                    "name": lv.name,
                    "sp_tip_mm": [r(v) for v in lv.sp_tip_mm],
                    "body_centre_mm": [r(v) for v in lv.body_centre_mm],
                    "upper_endplate_tilt_deg": r(lv.upper_endplate_tilt_deg),
                    "lower_endplate_tilt_deg": r(lv.lower_endplate_tilt_deg),
                    "axial_rotation_deg": r(lv.axial_rotation_deg),
                    "sagittal_deg": r(lv.sagittal_deg),
                }
                for lv in self.levels
            ],
            "curves": [
                {"upper": c.upper, "lower": c.lower, "cobb_deg": r(c.cobb_deg), "spa_deg": r(c.spa_deg)}
                for c in self.curves
            ],
            **self.extras,
        }


def spinous_line_tilts_deg(tips_mm: list[np.ndarray]) -> list[float]:
    """Tilt of the spinous-process line at each of the tips (ordered cranial to caudal)."""
    n = len(tips_mm)
    out = []
    for i in range(n):
        upper = tips_mm[max(i - 1, 0)]
        lower = tips_mm[min(i + 1, n - 1)]
        out.append(chord_tilt_deg(lower, upper))
    return out
