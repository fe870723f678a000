"""The reference standard a scan is scored against: the Cobb rule applied to the phantom's true vertebral tilts.

A phantom's spec lists the curves it was built with (``truth.json``'s ``curves``), but the spine it builds has more:
its tilt is zero at T1 and at L5, so a curve whose end vertebrae are tilted leaves a compensatory curve above and
below it, as large as the end vertebra's tilt (a 63.7° T9–L3 curve whose ends tilt ±31.8° has T1–T9 and L3–L5
curves of 31.8° too). A radiograph of that spine would be read with all of them, and so is the reference here:

- each level's true tilt is the mean of its two endplates' (``upper_endplate_tilt_deg``, ``lower_endplate_tilt_deg``);
- the end vertebrae are the alternating extremes of that tilt along the spine, with the same zig-zag rule and
  threshold (``min_curve_deg``, 5°) as the measurement (:func:`models.curvature.curves.find_curves`): the true
  tilts have no noise, so every reversal of at least that much is a curve, and smaller ones are no curve on either
  side;
- **Cobb** = upper endplate tilt of the upper end vertebra − lower endplate tilt of the lower one (as ``truth.json``
  defines it); **SPA** = the spinous-process line's tilt at the same two levels (``truth.json``'s chord rule).

A reference curve is **listed** when the spec names it: a listed curve of the same convexity shares more than half of
the shorter of the two spans (in levels). The others are *compensatory*. Both are scored; the listed ones stay
visible as such in the results.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from models.curvature.curves import find_curves
from models.phantom.truth import spinous_line_tilts_deg

REFERENCE_MIN_CURVE_DEG = 5.0  # the measurement's own threshold (models.curvature.measure.CurvatureConfig)


@dataclass(frozen=True)
class ReferenceCurve:
    """One curve of the true spine: end levels, signed angles [deg] (+ = convex to the patient's right) and whether
    the phantom's spec lists it."""

    upper: str
    lower: str
    cobb_deg: float
    spa_deg: float
    listed: bool

    @property
    def convex(self) -> str:
        return "right" if self.cobb_deg > 0 else "left"


def _span(levels: list[str], upper: str, lower: str) -> set[int]:
    return set(range(levels.index(upper), levels.index(lower) + 1))


def _is_listed(curve: ReferenceCurve, listed: list[dict[str, Any]], levels: list[str]) -> bool:
    span = _span(levels, curve.upper, curve.lower)
    for c in listed:
        if (c["cobb_deg"] > 0) != (curve.cobb_deg > 0):
            continue
        other = _span(levels, str(c["upper"]), str(c["lower"]))
        if len(span & other) > 0.5 * min(len(span), len(other)):
            return True
    return False


def reference_curves(truth: dict[str, Any], min_curve_deg: float = REFERENCE_MIN_CURVE_DEG) -> list[ReferenceCurve]:
    """The Cobb-rule curves of a ``sonospine.truth/1`` document's true tilts, cranial first (see the docstring)."""
    levels = list(truth["levels"])  # cranial to caudal
    names = [str(lv["name"]) for lv in levels]
    upper_tilt = np.array([float(lv["upper_endplate_tilt_deg"]) for lv in levels])
    lower_tilt = np.array([float(lv["lower_endplate_tilt_deg"]) for lv in levels])
    spa_tilt = spinous_line_tilts_deg([np.asarray(lv["sp_tip_mm"], dtype=float) for lv in levels])
    tilt_caudal_first = (0.5 * (upper_tilt + lower_tilt))[::-1]
    n = len(levels)
    curves = []
    for span in find_curves(tilt_caudal_first, min_curve_deg):
        up, low = n - 1 - span.upper, n - 1 - span.lower  # back to cranial-first indices
        curve = ReferenceCurve(
            upper=names[up],
            lower=names[low],
            cobb_deg=float(upper_tilt[up] - lower_tilt[low]),
            spa_deg=float(spa_tilt[up] - spa_tilt[low]),
            listed=False,
        )
        curves.append(curve)
    listed = list(truth.get("curves") or [])
    return sorted(
        (ReferenceCurve(c.upper, c.lower, c.cobb_deg, c.spa_deg, _is_listed(c, listed, names)) for c in curves),
        key=lambda c: names.index(c.upper),
    )


@dataclass(frozen=True)
class MeasuredSpan:
    """What the matching needs of a measured curve: its convexity and the y of its end vertebrae [mm, scan frame]."""

    convex: str
    upper_mm: float
    lower_mm: float


def match_reference(
    reference: list[ReferenceCurve], tip_y_mm: dict[str, float], measured: list[MeasuredSpan]
) -> dict[int, int]:
    """Reference curve index → measured curve index. Largest reference curve first, each takes the unused measured
    curve of its convexity whose span overlaps its own (tip y of its end levels, ``tip_y_mm``) the most; a reference
    curve without an overlapping one is missed. Largest first because a large curve's measured span also touches
    its small neighbours' at the shared end vertebra, and the large one must not lose its own curve to them."""
    used: set[int] = set()
    chosen: dict[int, int] = {}
    for k in sorted(range(len(reference)), key=lambda k: -abs(reference[k].cobb_deg)):
        curve = reference[k]
        lo, hi = sorted((tip_y_mm[curve.lower], tip_y_mm[curve.upper]))
        best, best_overlap = None, 0.0
        for i, m in enumerate(measured):
            if i in used or m.convex != curve.convex:
                continue
            m_lo, m_hi = sorted((m.lower_mm, m.upper_mm))
            overlap = min(hi, m_hi) - max(lo, m_lo)
            if overlap > best_overlap:
                best, best_overlap = i, overlap
        if best is not None:
            chosen[k] = best
            used.add(best)
    return chosen
