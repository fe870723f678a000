"""Run a whole scan headless (the CLI's ``sonospine scan`` and the main job): scan → frames → coronal → report.

The scan's folder gets ``frames/`` (``sonospine.frames/1``, appended during the sweep), ``telemetry.csv``
(50 Hz), ``force.png`` (force against target over the scan), ``coronal.png``, ``coronal_annotated.png``,
``curvature.json`` and ``report.json`` (``sonospine.report/1``).
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.scan.imaging import STORED_PIXEL_MM, STORED_SHAPE
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from controller.worker.job import Frame, JobTick

TELEMETRY_HZ = 50.0
TELEMETRY_FIELDS = (
    "time_s",
    "state",
    "force_n",
    "target_force_n",
    "x_m",
    "y_m",
    "z_m",
    "progress",
    "sweep_y_mm",
    "lateral_reference_mm",
    "lateral_offset_mm",
    "detection_confidence",
)


@dataclass(frozen=True)
class ScanOutcome:
    report: dict[str, Any]
    folder: Path
    wall_s: float
    simulated_s: float

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def stored_geometry() -> Any:
    from models.ultrasound import ProbeGeometry

    return ProbeGeometry(width_px=STORED_SHAPE[1], height_px=STORED_SHAPE[0], pixel_mm=STORED_PIXEL_MM)


def tracked_frame(frame: Frame, job: ScanJob) -> Any:
    """The job's frame as a ``models.reconstruction.TrackedFrame`` (patient frame, stored pixel grid)."""
    from models.reconstruction import FrameDetection, TrackedFrame

    d = frame.detection or {}
    scale = 640 / STORED_SHAPE[1]
    detection = None
    if d:
        detection = FrameDetection(
            present=bool(d["present"]) and d["confidence"] >= job.guidance.config.min_confidence,
            confidence=float(d["confidence"]),
            x_px=(float(d["x_px"]) + 0.5) / scale - 0.5,
            y_px=(float(d["y_px"]) + 0.5) / scale - 0.5,
            lateral_offset_mm=float(d["lateral_offset_mm"]),
        )
    force = float(-frame.T_world_probe[:3, 2] @ frame.wrench_world[:3])
    return TrackedFrame(frame.image, job.surface.to_patient(frame.T_world_probe), frame.time_s, force, detection)


def run_scan(
    plan: ScanPlan,
    folder: Path,
    *,
    on_progress: Callable[[JobTick], None] | None = None,
    analyse: bool = True,
) -> ScanOutcome:
    from models.reconstruction import FramesWriter

    folder.mkdir(parents=True, exist_ok=True)
    job = ScanJob(plan)
    t0 = time.perf_counter()
    job.start()
    period = 1.0 / TELEMETRY_HZ
    next_sample = 0.0
    samples: list[tuple[float, float, float]] = []
    with (
        FramesWriter(
            folder / "frames", geometry=stored_geometry(), background=True, meta={"plan": _plan_json(plan)}
        ) as frames,
        (folder / "telemetry.csv").open("w", newline="") as telemetry_file,
    ):
        telemetry = csv.writer(telemetry_file)
        telemetry.writerow(TELEMETRY_FIELDS)
        try:
            while not job.done:
                tick = job.step()
                if tick.frame is not None and tick.frame.detection and tick.frame.detection.get("in_sweep"):
                    frames.append(tracked_frame(tick.frame, job))
                if tick.time_s + 1e-9 >= next_sample or tick.done:
                    next_sample = tick.time_s + period
                    telemetry.writerow(_telemetry_row(tick))
                    samples.append((tick.time_s, tick.force_n or 0.0, tick.target_force_n or 0.0))
                    if on_progress is not None:
                        on_progress(tick)
        finally:
            job.close()
    scan_fields = job.result()
    scan_fields["artifacts"] = {"telemetry": "telemetry.csv", "frames": "frames", "force_plot": "force.png"}
    scan_fields["plan"] = _plan_json(plan)
    _force_plot(samples, job, folder / "force.png")
    wall = time.perf_counter() - t0
    report = scan_fields
    if analyse and scan_fields["frames"] > 10:
        from models.curvature import analyse_directory, build_report

        outcome = analyse_directory(folder / "frames", folder)
        report = build_report(outcome.report, scan_fields)
    else:
        from models.curvature import REPORT_SCHEMA

        report = {"schema": REPORT_SCHEMA, **scan_fields}
    report["durations"]["wall_s"] = round(time.perf_counter() - t0, 2)
    report["durations"]["real_time_factor"] = round(job.robot.time_s / wall, 2) if wall > 0 else None
    (folder / "report.json").write_text(json.dumps(jsonable(report), indent=2) + "\n")
    return ScanOutcome(report, folder, wall, job.robot.time_s)


def _telemetry_row(tick: JobTick) -> list[Any]:
    p = tick.T_world_probe[:3, 3] if tick.T_world_probe is not None else (math.nan,) * 3
    v = tick.values
    return [
        f"{tick.time_s:.3f}",
        tick.state,
        f"{tick.force_n:.4f}",
        f"{tick.target_force_n:.4f}",
        *(f"{c:.5f}" for c in p),
        f"{v['progress']:.4f}",
        f"{v['sweep_y_mm']:.2f}",
        f"{v['lateral_reference_mm']:.3f}",
        f"{v['lateral_offset_mm']:.3f}",
        f"{v['detection_confidence']:.3f}",
    ]


def _force_plot(samples: list[tuple[float, float, float]], job: ScanJob, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not samples:
        return
    a = np.asarray(samples)
    fig, ax = plt.subplots(figsize=(10, 3.6), constrained_layout=True)
    ax.plot(a[:, 0], a[:, 2], "r--", lw=1.5, label="target")
    ax.plot(a[:, 0], a[:, 1], "b-", lw=0.9, label="measured (F/T)")
    for t in job.procedure.status.transitions:
        ax.axvline(t.time_s, color="0.8", lw=0.6)
        ax.text(
            t.time_s,
            max(a[:, 1].max(), a[:, 2].max()) * 1.02,
            t.target,
            fontsize=7,
            rotation=90,
            va="bottom",
            color="0.4",
        )
    r = job.result()["force"]
    ax.set(
        xlabel="time [s]",
        ylabel="pressing force [N]",
        title=f"force during the scan — sweep RMS error {r['rms_error_n']:.3f} N, max {r['max_abs_error_n']:.3f} N",
    )
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plan_json(plan: ScanPlan) -> dict[str, Any]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in plan.__dict__.items()}


def jsonable(value: Any) -> Any:
    """JSON-ready: numpy scalars to Python, paths to strings, NaN/inf to null."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.floating | np.integer):
        return jsonable(value.item())
    if isinstance(value, Path):
        return str(value)
    return value
