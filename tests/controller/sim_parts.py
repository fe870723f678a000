"""The simulated set-up's parts for tests that run the scan job (the scan, the faults, the worker)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCAN_TIME_LIMIT_S = 120.0  # simulated: the tests' short sweeps end well within it


def sim_parts(phantom_dir: Path, *, start_level: str = "L3", rendering: str = "inline", **world: Any) -> Any:
    """The simulated set-up's parts with the phantom on the table; short test sweeps start at L3 (a lumbar stretch
    where every frame shows a spinous process)."""
    from controller.world import TechnicianConfig, WorldConfig
    from controller.world.parts import sim_scan_parts
    from controller.world.sim_world import SimWorld

    config = WorldConfig(
        phantom_dir=phantom_dir, rendering=rendering, technician=TechnicianConfig(start_level=start_level), **world
    )  # type: ignore[arg-type]
    return sim_scan_parts(SimWorld(config))


@dataclass
class ScanRun:
    job: Any  # controller.scan.job.ScanJob, closed
    ticks: list[Any]  # every JobTick, in order
    result: dict[str, Any]


def run_scan(plan: Any, parts: Any, *, on_tick: Callable[[Any, Any], None] | None = None) -> ScanRun:
    """Prepare, start and step a scan job to its end on the simulated clock (``on_tick(job, tick)`` after each
    tick: a test's stop button), then close it. Fails if the scan runs past two simulated minutes."""
    from controller.scan.job import ScanJob

    job = ScanJob.prepared(plan, parts)
    job.start()
    ticks: list[Any] = []
    try:
        while not job.done:
            ticks.append(job.step())
            if on_tick is not None:
                on_tick(job, ticks[-1])
            assert ticks[-1].time_s < SCAN_TIME_LIMIT_S, "the scan did not finish"
    finally:
        job.close()
    return ScanRun(job, ticks, job.result())
