"""Scoring one scan's report against its phantom's truth: curves matched to true curves, and levels named right.

Positions of the report are in its scan frame S, those of the truth in the phantom's frame P; the transform from
the world's placement of the patient (``T_scan_patient``) maps one into the other, as in
:mod:`controller.evaluation.score` (whose matching rule this follows, on the report's JSON and keeping the whole
measured curve, its Cobb-equivalent included).

**Curves.** The true curves are the reference standard of :mod:`controller.evaluation.reference`: the Cobb rule
on the phantom's true vertebral tilts, the compensatory curves above and below the spec's curves included (each
marked ``listed`` or not). Largest first, a true curve is matched to the measured curve of the same convexity whose
span (y of its end vertebrae) overlaps the true span the most; true curves left over are *missed*, measured curves
of 10° or more left over are *extra* (the rule of ``sonospine eval scans``).

**Levels.** Each true level's spinous-process tip is paired with the nearest measured tip (within half the local
level pitch); a level counts as right when that tip carries the level's name. A scan whose levels were not
identified gets no level right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.evaluation.reference import MeasuredSpan, match_reference, reference_curves

SIGNIFICANT_COBB_DEG = 10.0


@dataclass(frozen=True)
class CurveMatch:
    """A true curve (magnitudes [deg]) and the measured curve matched to it (``None``: missed)."""

    upper: str
    lower: str
    convex: str
    true_cobb_deg: float
    true_spa_deg: float
    measured: dict[str, Any] | None
    listed: bool = True  # the phantom's spec names this curve (False: a compensatory curve of the true spine)

    def measured_value(self, key: str) -> float | None:
        value = None if self.measured is None else self.measured.get(key)
        return float(value) if isinstance(value, int | float) and math.isfinite(value) else None

    @property
    def cobb_equivalent(self) -> dict[str, Any] | None:
        value = None if self.measured is None else self.measured.get("cobb_equivalent")
        return value if isinstance(value, dict) else None

    def to_json(self) -> dict[str, Any]:
        eq = self.cobb_equivalent
        return {
            "upper": self.upper,
            "lower": self.lower,
            "convex": self.convex,
            "true_cobb_deg": round(self.true_cobb_deg, 3),
            "true_spa_deg": round(self.true_spa_deg, 3),
            "listed": self.listed,
            "measured_cobb_deg": self.measured_value("cobb_estimate_deg"),
            "measured_spa_deg": self.measured_value("spa_deg"),
            "measured_levels": None if self.measured is None else self.measured.get("levels"),
            "cobb_equivalent_deg": None if eq is None else eq.get("deg"),
            "cobb_equivalent_ci95_deg": None if eq is None else eq.get("ci95_deg"),
        }


def true_tip_y_mm(truth: dict[str, Any], T_scan_patient: np.ndarray | None = None) -> dict[str, float]:
    """Each true spinous-process tip's y [mm] in the report's scan frame S (``T_scan_patient``: P in S [m], from
    ``controller.evaluation.score.T_scan_patient``; identity: the report is in P)."""
    T = np.eye(4) if T_scan_patient is None else np.asarray(T_scan_patient, dtype=float)
    return {
        str(level["name"]): float((T[:3, :3] @ (np.asarray(level["sp_tip_mm"], dtype=float) / 1e3) + T[:3, 3])[1] * 1e3)
        for level in truth["levels"]
    }


def match_curves(
    truth: dict[str, Any], report: dict[str, Any], T_scan_patient: np.ndarray | None = None
) -> tuple[list[CurveMatch], list[dict[str, Any]]]:
    """Match the report's curves to the reference curves of a ``sonospine.truth/1`` document; returns the matches
    (cranial first) and the extra measured curves of 10° or more."""
    tip_y = true_tip_y_mm(truth, T_scan_patient)
    measured = list(report.get("curves") or [])
    reference = reference_curves(truth)
    spans = [MeasuredSpan(str(m.get("convex")), float(m["upper_mm"]), float(m["lower_mm"])) for m in measured]
    chosen = match_reference(reference, tip_y, spans)
    used = set(chosen.values())
    matches = [
        CurveMatch(
            upper=curve.upper,
            lower=curve.lower,
            convex=curve.convex,
            true_cobb_deg=abs(curve.cobb_deg),
            true_spa_deg=abs(curve.spa_deg),
            measured=measured[chosen[k]] if k in chosen else None,
            listed=curve.listed,
        )
        for k, curve in enumerate(reference)
    ]
    extra = [
        m
        for i, m in enumerate(measured)
        if i not in used and float(m.get("cobb_estimate_deg") or m.get("spa_deg") or 0.0) >= SIGNIFICANT_COBB_DEG
    ]
    return matches, extra


@dataclass(frozen=True)
class LevelScore:
    levels: int  # true levels in the scan
    named_right: int
    identified: bool
    wrong: tuple[str, ...]  # true names of the levels named wrong or not at all

    @property
    def accuracy(self) -> float:
        return self.named_right / self.levels if self.levels else 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "levels": self.levels,
            "named_right": self.named_right,
            "identified": self.identified,
            "accuracy": round(self.accuracy, 4),
            "wrong": list(self.wrong),
        }


def score_levels(
    truth: dict[str, Any], tips: list[dict[str, Any]], T_scan_patient: np.ndarray | None = None
) -> LevelScore:
    """Levels named right: every true tip against the nearest measured tip (``curvature.json``'s
    ``spinous_tips``, each with its ``y_mm`` and ``level``)."""
    by_name = true_tip_y_mm(truth, T_scan_patient)
    names = [str(level["name"]) for level in truth["levels"]]
    true_y = np.array([by_name[n] for n in names])
    measured_y = np.array([float(t["y_mm"]) for t in tips], dtype=float)
    measured_names = [t.get("level") for t in tips]
    identified = any(n is not None for n in measured_names)
    right, wrong = 0, []
    for k, (name, y) in enumerate(zip(names, true_y, strict=True)):
        neighbours = [abs(true_y[j] - y) for j in (k - 1, k + 1) if 0 <= j < len(true_y)]
        tolerance = 0.5 * min(neighbours) if neighbours else 15.0
        if measured_y.size:
            j = int(np.argmin(np.abs(measured_y - y)))
            if abs(measured_y[j] - y) <= tolerance and measured_names[j] == name:
                right += 1
                continue
        wrong.append(name)
    return LevelScore(len(names), right, identified, tuple(wrong))
