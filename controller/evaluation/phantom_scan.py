"""One population phantom end to end: build it, run the full closed-loop scan, score the report against the truth.

:func:`closed_loop_scan` is the only place that knows how a whole scan is started; everything else in the
evaluation calls it, so a new scan entry point replaces it here alone.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.evaluation.population import PopulationPhantom
from controller.evaluation.scoring import match_curves, score_levels

RESULT_SCHEMA = "sonospine.population-result/1"
KEPT_FILES = ("report.json", "curvature.json", "coronal.png", "coronal_annotated.png", "force.png")


@dataclass(frozen=True)
class ScanSettings:
    speed_mm_s: float = 3.0  # the clinical sweep speed
    keep_frames: bool = False  # the frames are ~0.3–0.5 GB a scan; the population keeps only the report and images
    niceness: int = 0  # each scan task lowers its own priority by this much (Ray's own processes keep theirs)


@dataclass(frozen=True)
class ScanRun:
    """What a finished closed-loop scan gives the scoring: its report, the truth and where the truth sits."""

    report: dict[str, Any]  # sonospine.report/1
    truth: dict[str, Any]  # sonospine.truth/1, in the phantom's frame P [mm]
    T_scan_patient: np.ndarray  # (4, 4) P in the report's scan frame S [m]


def closed_loop_scan(phantom_dir: Path, folder: Path, *, target_force_n: float, speed_mm_s: float) -> ScanRun:
    """The full closed-loop scan of the phantom in ``phantom_dir`` into ``folder``, through the simulated world's
    sensing boundary (the one place that knows how a whole scan is started)."""
    from controller.evaluation.scans import scan_phantom
    from controller.evaluation.score import T_scan_patient
    from controller.scan.plan import ScanPlan

    plan = ScanPlan(target_force_n=target_force_n, speed_mm_s=speed_mm_s, imaging="inline")
    # in the task's own process: a helper process per scan can miss its start-up deadline on a loaded node, and a
    # population measures angles, not the loop's real-time margin
    outcome, sim = scan_phantom(phantom_dir, plan, folder, world={"rendering": "inline"})
    return ScanRun(outcome.report.to_json(), sim.truth.to_json(), T_scan_patient(outcome.report, sim.T_world_patient))


def scored_fields(
    truth: dict[str, Any], report: dict[str, Any], curvature: dict[str, Any], T_scan_patient: np.ndarray
) -> dict[str, Any]:
    """The scored part of a result: the reference curves matched to the measured ones, the extra curves, the spec's
    listed curves as ``truth.json`` has them (for reading beside the reference) and the levels named right."""
    matches, extra = match_curves(truth, report, T_scan_patient)
    levels = score_levels(truth, list(curvature.get("spinous_tips") or []), T_scan_patient)
    return {
        "curves": [m.to_json() for m in matches],
        "extra_curves": extra,
        "listed_curves": list(truth.get("curves") or []),
        "levels": levels.to_json(),
    }


def evaluate_member(member: PopulationPhantom, workdir: Path, settings: ScanSettings) -> dict[str, Any]:
    """Scan and score one phantom; returns the ``sonospine.population-result/1`` document. The scan's own files
    stay in ``workdir`` (frames only with ``keep_frames``)."""
    from controller.scan.plan import force_for_bmi
    from models.phantom import build_phantom, parse_spec

    t0 = time.perf_counter()
    spec = parse_spec(member.spec)
    phantom_dir = workdir / "phantom"
    phantom = build_phantom(spec)
    phantom.save(phantom_dir)
    scan_dir = workdir / "scan"
    scan_dir.mkdir(parents=True, exist_ok=True)
    error = None
    try:
        run = closed_loop_scan(
            phantom_dir, scan_dir, target_force_n=force_for_bmi(spec.bmi), speed_mm_s=settings.speed_mm_s
        )
    except Exception as exc:  # a scan that fails is a result of the population, not the end of the run
        run, error = ScanRun({}, phantom.truth.to_json(), np.eye(4)), f"{type(exc).__name__}: {exc}"
    report = run.report
    curvature_path = scan_dir / "curvature.json"
    curvature = json.loads(curvature_path.read_text()) if curvature_path.is_file() else {}
    if not settings.keep_frames:
        shutil.rmtree(scan_dir / "frames", ignore_errors=True)
    return {
        "schema": RESULT_SCHEMA,
        "index": member.index,
        "phantom": member.name,
        "pattern": member.pattern,
        "spec": member.spec,
        "state": report.get("state", "failed"),
        "error": error or report.get("stop_reason"),
        **scored_fields(run.truth, report, curvature, run.T_scan_patient),
        "coverage": report.get("coverage"),
        "force": report.get("force"),
        "tracking": report.get("tracking"),
        "qp_failures": report.get("qp_failures"),
        "safety_stops": sum(1 for e in report.get("safety_events") or [] if e.get("verdict") == "stop"),
        "wall_s": round(time.perf_counter() - t0, 1),
        "real_time_factor": (report.get("durations") or {}).get("real_time_factor"),
    }


def scan_files(workdir: Path) -> dict[str, bytes]:
    """The small files of a finished scan (report, curvature, images) to keep beside its result."""
    scan_dir = workdir / "scan"
    return {name: (scan_dir / name).read_bytes() for name in KEPT_FILES if (scan_dir / name).is_file()}
