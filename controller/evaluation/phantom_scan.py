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

from controller.evaluation.population import PopulationPhantom
from controller.evaluation.scoring import match_curves, score_levels

RESULT_SCHEMA = "sonospine.population-result/1"
KEPT_FILES = ("report.json", "curvature.json", "coronal.png", "coronal_annotated.png", "force.png")


@dataclass(frozen=True)
class ScanSettings:
    speed_mm_s: float = 3.0  # the clinical sweep speed
    keep_frames: bool = False  # the frames are ~0.3–0.5 GB a scan; the population keeps only the report and images


def closed_loop_scan(phantom_dir: Path, folder: Path, *, target_force_n: float, speed_mm_s: float) -> dict[str, Any]:
    """The full closed-loop scan of the phantom in ``phantom_dir`` into ``folder``; returns its ``report.json``."""
    from controller.scan.plan import ScanPlan
    from controller.scan.run import run_scan

    plan = ScanPlan(phantom_dir=phantom_dir, target_force_n=target_force_n, speed_mm_s=speed_mm_s, imaging="inline")
    return run_scan(plan, folder).report


def evaluate_member(member: PopulationPhantom, workdir: Path, settings: ScanSettings) -> dict[str, Any]:
    """Scan and score one phantom; returns the ``sonospine.population-result/1`` document. The scan's own files
    stay in ``workdir`` (frames only with ``keep_frames``)."""
    from controller.scan.plan import force_for_bmi
    from models.phantom import build_phantom, parse_spec

    t0 = time.perf_counter()
    spec = parse_spec(member.spec)
    phantom_dir = workdir / "phantom"
    build_phantom(spec).save(phantom_dir)
    truth = json.loads((phantom_dir / "truth.json").read_text())
    scan_dir = workdir / "scan"
    scan_dir.mkdir(parents=True, exist_ok=True)
    error = None
    try:
        report = closed_loop_scan(
            phantom_dir, scan_dir, target_force_n=force_for_bmi(spec.bmi), speed_mm_s=settings.speed_mm_s
        )
    except Exception as exc:  # a scan that fails is a result of the population, not the end of the run
        report, error = {}, f"{type(exc).__name__}: {exc}"
    curvature_path = scan_dir / "curvature.json"
    curvature = json.loads(curvature_path.read_text()) if curvature_path.is_file() else {}
    matches, extra = match_curves(truth, report)
    levels = score_levels(truth, list(curvature.get("spinous_tips") or []))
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
        "curves": [m.to_json() for m in matches],
        "extra_curves": extra,
        "levels": levels.to_json(),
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
