"""Scan a set of phantoms end to end and compare the measured angles with their truth (issue 5's acceptance).

The set (``controller/scan/phantoms/evaluation``) covers single, double and thoracolumbar curves with Cobb angles of
10°–45° and soft tissue 10–35 mm deep. None of them was seen by the detector in training: its phantoms are drawn
at random from their own seed streams (``models.detector.data``).

A true curve is matched to the measured curve of the same convexity whose span (y of its end vertebrae) overlaps
the true span the most; unmatched true curves count as missed, and measured curves of 10° or more that match no
true curve are reported as extra (compensatory curves the truth does not list).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.scan.plan import ScanPlan, force_for_bmi
from controller.scan.recording import jsonable
from controller.scan.run import run_scan
from controller.worker.job import JobTick

EVALUATION_SET = Path(__file__).resolve().parent / "phantoms" / "evaluation"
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

    @property
    def matched(self) -> bool:
        return self.measured_cobb_deg is not None

    @property
    def cobb_error_deg(self) -> float:
        return abs(self.measured_cobb_deg - self.true_cobb_deg) if self.measured_cobb_deg is not None else math.inf

    @property
    def spa_error_deg(self) -> float:
        return abs(self.measured_spa_deg - self.true_spa_deg) if self.measured_spa_deg is not None else math.inf


def compare_curves(truth: Any, report: dict[str, Any]) -> tuple[list[CurveComparison], list[dict[str, Any]]]:
    """Match the report's curves to the phantom's true curves; returns the comparisons and the extra curves."""
    tip_y = {level.name: level.sp_tip_mm[1] for level in truth.levels}
    measured = list(report.get("curves") or [])
    used: set[int] = set()
    comparisons = []
    for curve in truth.curves:
        lo, hi = sorted((tip_y[curve.lower], tip_y[curve.upper]))
        convex = "right" if curve.cobb_deg > 0 else "left"
        best, best_overlap = None, 0.0
        for i, m in enumerate(measured):
            if i in used or m["convex"] != convex:
                continue
            m_lo, m_hi = sorted((m["lower_mm"], m["upper_mm"]))
            overlap = min(hi, m_hi) - max(lo, m_lo)
            if overlap > best_overlap:
                best, best_overlap = i, overlap
        if best is not None:
            used.add(best)
        m = measured[best] if best is not None else None
        comparisons.append(
            CurveComparison(
                upper=curve.upper,
                lower=curve.lower,
                convex=convex,
                true_cobb_deg=abs(curve.cobb_deg),
                true_spa_deg=abs(curve.spa_deg),
                measured_cobb_deg=None if m is None else float(m["cobb_estimate_deg"]),
                measured_spa_deg=None if m is None else float(m["spa_deg"]),
            )
        )
    extra = [
        m for i, m in enumerate(measured) if i not in used and float(m["cobb_estimate_deg"]) >= SIGNIFICANT_COBB_DEG
    ]
    return comparisons, extra


def evaluate_phantom(
    spec_path: Path, out: Path, speed_mm_s: float = 3.0, on_progress: Callable[[JobTick], None] | None = None
) -> dict[str, Any]:
    from models.phantom import build_phantom, load_spec

    spec = load_spec(spec_path)
    phantom = build_phantom(spec)
    phantom_dir = out / "phantom"
    phantom.save(phantom_dir)
    plan = ScanPlan(phantom_dir=phantom_dir, target_force_n=force_for_bmi(spec.bmi), speed_mm_s=speed_mm_s)
    outcome = run_scan(plan, out, on_progress=on_progress)
    report = outcome.report
    comparisons, extra = compare_curves(phantom.truth, report)
    return {
        "phantom": spec.name,
        "state": report["state"],
        "stop_reason": report.get("stop_reason"),
        "tissue_depth_mm": spec.tissue_depth_mm,
        "bmi": spec.bmi,
        "curves": [
            {**c.__dict__, "cobb_error_deg": c.cobb_error_deg, "spa_error_deg": c.spa_error_deg} for c in comparisons
        ],
        "extra_curves": extra,
        "force": report["force"],
        "tracking": report["tracking"],
        "qp_failures": report["qp_failures"],
        "safety_stops": sum(1 for e in report["safety_events"] if e["verdict"] == "stop"),
        "real_time_factor": outcome.real_time_factor,
        "wall_s": outcome.wall_s,
        "imaging_s": (report.get("imaging") or {}).get("seconds", {}).get("total"),
    }


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    curves = [c for r in results for c in r["curves"]]
    spa = np.array([c["spa_error_deg"] for c in curves])
    cobb = np.array([c["cobb_error_deg"] for c in curves])
    return {
        "phantoms": len(results),
        "curves": len(curves),
        "curves_missed": int(np.sum(~np.isfinite(cobb))),
        "spa_error_mean_deg": float(np.mean(spa)),
        "spa_error_max_deg": float(np.max(spa)),
        "cobb_error_mean_deg": float(np.mean(cobb)),
        "cobb_error_max_deg": float(np.max(cobb)),
        "extra_curves": sum(len(r["extra_curves"]) for r in results),
        "force_max_abs_error_n": max(r["force"]["max_abs_error_n"] for r in results),
        "force_rms_error_n": max(r["force"]["rms_error_n"] for r in results),
        "lateral_rms_mm": max(r["tracking"]["lateral_rms_mm"] for r in results),
        "qp_failures": sum(r["qp_failures"] for r in results),
        "safety_stops": sum(r["safety_stops"] for r in results),
        "completed": all(r["state"] == "done" for r in results),
        "real_time_factor_median": float(np.median([r["real_time_factor"] for r in results])),
        "imaging_s_max": max((r["imaging_s"] or 0.0) for r in results),
    }


def evaluate_set(
    out: Path, specs: list[Path] | None = None, speed_mm_s: float = 3.0, on_phantom: Callable[[str], None] | None = None
) -> dict[str, Any]:
    specs = specs or sorted(EVALUATION_SET.glob("*.json"))
    results = []
    for spec in specs:
        if on_phantom is not None:
            on_phantom(spec.stem)
        results.append(evaluate_phantom(spec, out / spec.stem, speed_mm_s))
    document = {"summary": summarise(results), "phantoms": results}
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(json.dumps(jsonable(document), indent=2) + "\n")
    return document
