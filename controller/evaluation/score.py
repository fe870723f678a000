"""One report against its phantom's truth: the true curves matched to the measured ones.

The report's positions are in the scan frame S (built from the technician's marks); the truth's in the phantom's
frame P. ``T_scan_patient`` (from the world's placement of the patient and the report's ``T_world_scan``) maps
one into the other, so a mark a few millimetres off moves the measured levels, as it would on a patient.

The true curves are the reference standard of :mod:`controller.evaluation.reference` (the Cobb rule on the
phantom's true vertebral tilts: the spec's curves and the compensatory ones above and below them, each marked
``listed`` or not). Largest first, a true curve is matched to the measured curve of the same convexity whose span
(y of its end vertebrae) overlaps the true span the most; unmatched true curves count as missed, and measured curves
of 10° or more that match no true curve are reported as extra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.evaluation.reference import MeasuredSpan, match_reference, reference_curves
from controller.evaluation.scoring import true_tip_y_mm
from controller.scan.report import CurveRecord, ScanReport
from controller.types import FloatArray

SIGNIFICANT_COBB_DEG = 10.0


@dataclass(frozen=True)
class CurveComparison:
    upper: str
    lower: str
    convex: str
    true_cobb_deg: float
    true_spa_deg: float
    measured_cobb_deg: float | None
    measured_spa_deg: float | None
    listed: bool = True  # the phantom's spec names this curve (False: a compensatory curve of the true spine)

    @property
    def matched(self) -> bool:
        return self.measured_cobb_deg is not None

    @property
    def cobb_error_deg(self) -> float:
        return abs(self.measured_cobb_deg - self.true_cobb_deg) if self.measured_cobb_deg is not None else math.inf

    @property
    def spa_error_deg(self) -> float:
        return abs(self.measured_spa_deg - self.true_spa_deg) if self.measured_spa_deg is not None else math.inf


@dataclass(frozen=True)
class Comparison:
    curves: list[CurveComparison]
    extra: list[CurveRecord]


def T_scan_patient(report: ScanReport, T_world_patient: FloatArray) -> FloatArray:
    """(4, 4) the phantom's frame P in the report's scan frame S (identity for a report without a region)."""
    if report.region is None:
        return np.eye(4)
    return np.linalg.inv(np.asarray(report.region.T_world_scan)) @ T_world_patient


def compare_curves(truth: Any, report: ScanReport, T_world_patient: FloatArray | None = None) -> Comparison:
    """Match the report's curves to the phantom's true curves (see the module docstring)."""
    document = truth.to_json()
    tip_y = true_tip_y_mm(document, T_scan_patient(report, np.eye(4) if T_world_patient is None else T_world_patient))
    measured = list(report.curves)
    reference = reference_curves(document)
    chosen = match_reference(reference, tip_y, [MeasuredSpan(m.convex, m.upper_mm, m.lower_mm) for m in measured])
    used = set(chosen.values())
    comparisons = []
    for k, curve in enumerate(reference):
        match = measured[chosen[k]] if k in chosen else None
        comparisons.append(
            CurveComparison(
                upper=curve.upper,
                lower=curve.lower,
                convex=curve.convex,
                true_cobb_deg=abs(curve.cobb_deg),
                true_spa_deg=abs(curve.spa_deg),
                measured_cobb_deg=None if match is None else match.cobb_estimate_deg,
                measured_spa_deg=None if match is None else match.spa_deg,
                listed=curve.listed,
            )
        )
    extra = [
        m
        for i, m in enumerate(measured)
        if i not in used and m.cobb_estimate_deg is not None and m.cobb_estimate_deg >= SIGNIFICANT_COBB_DEG
    ]
    return Comparison(comparisons, extra)
