"""Run a whole scan headless (``sonospine scan`` and ``sonospine demo``): scan → frames → coronal → report.

The scan's folder gets what ``RecordedScan`` writes (``frames/``, ``force.png``, ``coronal.png``,
``coronal_annotated.png``, ``curvature.json``) plus ``telemetry.csv`` (50 Hz) and ``report.json``
(``sonospine.report/1``). In the console the worker process runs the same ``RecordedScan``.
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

from controller.job import JobTick
from controller.scan.plan import ScanPlan
from controller.scan.recording import PartsFactory, RecordedScan
from controller.scan.report import ScanReport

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
    report: ScanReport
    folder: Path
    wall_s: float
    simulated_s: float

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def run_scan(
    plan: ScanPlan,
    make_parts: PartsFactory,
    folder: Path,
    *,
    on_progress: Callable[[JobTick], None] | None = None,
    analyse: bool = True,
) -> ScanOutcome:
    """Run a whole scan with the parts ``make_parts`` builds (``controller.world.parts`` for the simulation)."""
    scan = RecordedScan(plan, make_parts, folder, analyse=analyse)
    t0 = time.perf_counter()
    scan.start()
    period = 1.0 / TELEMETRY_HZ
    next_sample = 0.0
    with (folder / "telemetry.csv").open("w", newline="") as telemetry_file:
        telemetry = csv.writer(telemetry_file)
        telemetry.writerow(TELEMETRY_FIELDS)
        try:
            while not scan.done:
                tick = scan.step()
                if tick.time_s + 1e-9 >= next_sample or tick.done:
                    next_sample = tick.time_s + period
                    telemetry.writerow(_telemetry_row(tick))
                    if on_progress is not None:
                        on_progress(tick)
        finally:
            scan.close()
    simulated_s = scan.job.time_s
    report = scan.report()
    wall = time.perf_counter() - t0
    durations = report.durations.model_copy(
        update={"wall_s": round(wall, 2), "real_time_factor": round(simulated_s / wall, 2) if wall > 0 else None}
    )
    report = report.model_copy(update={"durations": durations})
    (folder / "report.json").write_text(json.dumps(report.to_json(), indent=2) + "\n")
    return ScanOutcome(report, folder, wall, simulated_s)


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
