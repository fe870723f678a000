"""A whole headless scan through the xArm double, paced in real time as the worker paces a hardware robot.

``run_scan`` (``controller.scan.run``) ticks as fast as it can, which is right for the simulation (its clock is
the physics); a hardware arm's clock is the wall's, so each tick here waits for its period (one servo step), and
a tick that comes late is counted, not caught up.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan
from controller.scan.recording import RecordedScan
from controller.scan.report import ScanReport


@dataclass(frozen=True)
class PacedScanOutcome:
    report: ScanReport
    folder: Path
    wall_s: float
    ticks: int
    late_ticks: int  # ticks that started more than one period after their time


def run_paced_scan(
    plan: ScanPlan, parts: ScanParts, folder: Path, *, max_wall_s: float = 600.0, analyse: bool = True
) -> PacedScanOutcome:
    # Each tick waits on three round trips to the box; after each, this thread needs the GIL back from whichever
    # thread holds it (the detector's, the frame writer's): at the default 5 ms switch interval that is most of a tick.
    sys.setswitchinterval(0.0005)
    scan = RecordedScan(plan, lambda: parts, folder, analyse=analyse)
    scan.start()
    period = scan.dt_s
    ticks = late = 0
    t0 = time.monotonic()
    next_tick = t0
    try:
        while not scan.done:
            if time.monotonic() - t0 > max_wall_s:
                scan.request_stop(f"the paced scan ran longer than {max_wall_s} s")
            scan.step()
            ticks += 1
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                late += 1
                next_tick = time.monotonic()
    finally:
        scan.close()
    report = scan.report()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "report.json").write_text(json.dumps(report.to_json(), indent=2) + "\n")
    return PacedScanOutcome(report, folder, time.monotonic() - t0, ticks, late)
