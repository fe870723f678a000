"""``sonospine bench loop``: does the control loop keep its period on a busy machine?

The real worker process (``python -m controller.worker``, as the backend starts it) runs the board job — the
QP controller against the simulated arm, paced in real time at its control period — while this process sends it
the backend's heartbeats. Each phase runs under a CPU load made with ``stress-ng --cpu K`` (Debian; ``make
stress-ng``) and with the loop's real-time priority (``controller.worker.scheduling``: 0 = the normal class).
The worker's own loop statistics answer the question:
deadline misses (ticks whose command was not out within their period), how late paced ticks started (median, p99,
max) and the step time. Prints JSON, one entry per phase, all in one run (compare phases, not runs: the machine is
noisy).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from typing import Any

import typer

from controller.worker.protocol import Done, Heartbeat, Start
from controller.worker.scheduling import MAX_RT_PRIORITY
from controller.worker.spawn import SpawnedWorker, spawn_worker

bench = typer.Typer()

HEARTBEAT_PERIOD_S = 0.05
BOARD_SPEED_M_S = 0.02  # stays on the board's face for the run's length (see tests/e2e/conftest.py)


@contextlib.contextmanager
def _cpu_load(hogs: int) -> Iterator[None]:
    if hogs == 0:
        yield
        return
    stress_ng = shutil.which("stress-ng")
    if stress_ng is None:
        raise typer.BadParameter("stress-ng is not installed (make stress-ng)", param_hint="--cpu")
    process = subprocess.Popen([stress_ng, "--cpu", str(hogs), "--quiet"], stdout=subprocess.DEVNULL)
    try:
        yield
    finally:
        process.kill()
        process.wait(10)


def _done(worker: SpawnedWorker) -> bool:
    return any(isinstance(e, Done) for e in list(worker.events))


def run_phase(seconds: float, rt_priority: int) -> dict[str, Any]:
    """One board run in a fresh worker process; its ``Done.loop`` statistics and how the run ended."""
    worker = spawn_worker()
    with tempfile.TemporaryDirectory(prefix="sonospine-bench-loop-") as artifacts:
        params = {"duration_s": seconds, "speed_m_s": BOARD_SPEED_M_S}
        start = Start(1, "board", params, artifacts, realtime=True, backend_silence_s=2.0, rt_priority=rt_priority)
        worker.link.send(start)
        seq = 0
        while not _done(worker) and worker.process.poll() is None:
            worker.link.send(Heartbeat(seq))
            seq += 1
            time.sleep(HEARTBEAT_PERIOD_S)
        worker.process.wait(60)
        worker.close()
    done = [e for e in worker.events if isinstance(e, Done)]
    if not done:
        ended = f"worker exited {worker.process.returncode} without a result"
        return {"rt_priority_asked": rt_priority, "ended": ended}
    loop = done[0].loop
    return {
        "rt_priority_asked": rt_priority,
        "rt_priority": int(loop.get("rt_priority", 0)),  # 0 if the system did not permit the real-time class
        "ended": done[0].stop_reason or "done",
        "ticks": int(loop.get("ticks", 0)),
        "deadline_misses": int(loop.get("deadline_misses", 0)),
        "overruns": int(loop.get("overruns", 0)),
        "late_median_us": round(loop.get("late_median_us", 0.0), 1),
        "late_p99_us": round(loop.get("late_p99_us", 0.0), 1),
        "late_max_us": round(loop.get("late_max_us", 0.0), 1),
        "step_median_us": round(loop.get("step_median_us", 0.0), 1),
        "step_p99_us": round(loop.get("step_p99_us", 0.0), 1),
    }


@bench.command("loop")
def bench_loop(
    seconds: float = typer.Option(15.0, min=2.0, max=120.0, help="length of each board run [s]"),
    cpu: list[int] = typer.Option([0, 4], help="stress-ng CPU hogs per phase (repeat the option)"),
    rt_priority: list[int] = typer.Option([0, 10], help="the loop's SCHED_FIFO priority per phase (0: normal class)"),
) -> None:
    """Deadline misses and tick lateness of the real control loop, per CPU load and real-time priority."""
    for hogs in cpu:
        if not 0 <= hogs <= 64:
            raise typer.BadParameter(f"cpu={hogs}; allowed 0–64 hogs", param_hint="--cpu")
    for value in rt_priority:
        if not 0 <= value <= MAX_RT_PRIORITY:
            raise typer.BadParameter(f"rt_priority={value}; allowed 0–{MAX_RT_PRIORITY}", param_hint="--rt-priority")
    phases = []
    for hogs in cpu:
        with _cpu_load(hogs):
            for value in rt_priority:
                result = run_phase(seconds, value)
                phases.append({"cpu_hogs": hogs, **result})
                typer.echo(json.dumps(phases[-1]), err=True)
    typer.echo(json.dumps({"cores": os.cpu_count(), "seconds": seconds, "phases": phases}, indent=2))
