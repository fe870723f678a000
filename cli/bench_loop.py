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
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from typing import Any

import typer

from controller.worker.link import Link
from controller.worker.protocol import EVENTS, Done, Heartbeat, Start
from controller.worker.scheduling import MAX_RT_PRIORITY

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


def run_phase(seconds: float, rt_priority: int) -> dict[str, Any]:
    """One board run in a fresh worker process; its ``Done.loop`` statistics and how the run ended."""
    backend_sock, worker_sock = socket.socketpair()
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.worker", "--fd", str(worker_sock.fileno())],
        pass_fds=[worker_sock.fileno()],
        stderr=subprocess.DEVNULL,
    )
    worker_sock.close()
    link = Link(backend_sock, EVENTS)
    done: list[Done] = []
    reader = threading.Thread(target=lambda: done.extend(m for m in link.receive() if isinstance(m, Done)))
    reader.start()
    with tempfile.TemporaryDirectory(prefix="sonospine-bench-loop-") as artifacts:
        params = {"duration_s": seconds, "speed_m_s": BOARD_SPEED_M_S}
        start = Start(1, "board", params, artifacts, realtime=True, backend_silence_s=2.0, rt_priority=rt_priority)
        link.send(start)
        seq = 0
        while not done and proc.poll() is None:
            link.send(Heartbeat(seq))
            seq += 1
            time.sleep(HEARTBEAT_PERIOD_S)
        proc.wait(60)
        reader.join(10)
    link.close()
    if not done:
        return {"rt_priority_asked": rt_priority, "ended": f"worker exited {proc.returncode} without a result"}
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
