"""Scan a set of phantoms end to end and compare the measured angles with their truth (the scan's acceptance).

The set (``controller/world/phantoms/evaluation``) covers single, double and thoracolumbar curves with Cobb angles of
10°–45° and soft tissue 10–35 mm deep. None of them was seen by the detector in training: its phantoms are drawn
at random from their own seed streams (``models.detector.data``). Each scan runs through the sensing boundary like
any other: the back from the simulated depth camera, the region from the simulated technician, the images from the
simulated scanner; only the scoring here (``controller.evaluation.score``) reads the truth.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from controller.evaluation.score import compare_curves
from controller.job import JobTick
from controller.scan.plan import ScanPlan, force_for_bmi
from controller.scan.run import ScanOutcome, run_scan
from controller.world import WorldConfig
from controller.world.config import EVALUATION_SET
from controller.world.parts import sim_scan_parts
from controller.world.sim_world import SimWorld


def scan_phantom(
    phantom_dir: Path,
    plan: ScanPlan,
    out: Path,
    *,
    world: dict[str, Any] | None = None,
    on_progress: Callable[[JobTick], None] | None = None,
) -> tuple[ScanOutcome, SimWorld]:
    """One closed-loop scan of the phantom in ``phantom_dir`` on the simulated table; returns the outcome and the
    world (whose truth scores it)."""
    sim = SimWorld(WorldConfig(phantom_dir=phantom_dir, **(world or {})))
    outcome = run_scan(plan, lambda: sim_scan_parts(sim), out, on_progress=on_progress)
    return outcome, sim


def evaluate_phantom(
    spec_path: Path, out: Path, speed_mm_s: float = 3.0, on_progress: Callable[[JobTick], None] | None = None
) -> dict[str, Any]:
    from models.phantom import build_phantom, load_spec

    spec = load_spec(spec_path)
    phantom = build_phantom(spec)
    phantom_dir = out / "phantom"
    phantom.save(phantom_dir)
    plan = ScanPlan(target_force_n=force_for_bmi(spec.bmi), speed_mm_s=speed_mm_s)
    outcome, sim = scan_phantom(phantom_dir, plan, out, on_progress=on_progress)
    report = outcome.report
    comparison = compare_curves(sim.truth, report, sim.T_world_patient)
    comparisons, extra = comparison.curves, comparison.extra
    return {
        "phantom": spec.name,
        "state": report.state,
        "stop_reason": report.stop_reason,
        "tissue_depth_mm": spec.tissue_depth_mm,
        "bmi": spec.bmi,
        "curves": [
            {**c.__dict__, "cobb_error_deg": c.cobb_error_deg, "spa_error_deg": c.spa_error_deg} for c in comparisons
        ],
        "extra_curves": [m.model_dump() for m in extra],
        "force": report.force.model_dump(),
        "tracking": report.tracking.model_dump(),
        "qp_failures": report.qp_failures,
        "safety_stops": sum(1 for e in report.safety_events if e.verdict == "stop"),
        "real_time_factor": outcome.real_time_factor,
        "wall_s": outcome.wall_s,
        "imaging_s": report.imaging.seconds.get("total") if report.imaging is not None else None,
        "region": report.region.model_dump() if report.region is not None else None,
    }


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    curves = [c for r in results for c in r["curves"]]
    spa = np.array([c["spa_error_deg"] for c in curves])
    cobb = np.array([c["cobb_error_deg"] for c in curves])
    found = np.isfinite(cobb)  # the errors are of the curves found; the missed ones are counted
    significant = np.array([c["true_cobb_deg"] >= 10.0 for c in curves], dtype=bool)
    return {
        "phantoms": len(results),
        "curves": len(curves),
        "curves_compensatory": sum(1 for c in curves if not c["listed"]),  # of the true spine, not in the spec
        "curves_missed": int(np.sum(~found)),
        "curves_missed_10_deg_or_more": int(np.sum(~found & significant)),
        "spa_error_mean_deg": float(np.mean(spa[found])) if found.any() else None,
        "spa_error_max_deg": float(np.max(spa[found])) if found.any() else None,
        "cobb_error_mean_deg": float(np.mean(cobb[found])) if found.any() else None,
        "cobb_error_max_deg": float(np.max(cobb[found])) if found.any() else None,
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
    (out / "evaluation.json").write_text(json.dumps(_jsonable(document), indent=2) + "\n")
    return document


def _jsonable(value: Any) -> Any:
    """JSON-ready: numpy scalars to Python, NaN/inf to null."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
