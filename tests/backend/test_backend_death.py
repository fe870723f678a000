"""The whole system when the backend dies or freezes mid-sweep: a real ``sonospine serve`` process, a scan started
over its API, then ``SIGKILL`` or ``SIGSTOP`` of the server. The worker must stop the robot by itself within what
docs/safety.md promises ("The backend's heartbeat"):

- dead (the kernel closes its link and the pulse's pipe): the worker stops at its next tick, for the closed link
  (not after waiting out 200 ms of silence), and in any case within the limit of a silent backend (2.2 s);
- frozen: the pulse bridges ``backend_patience_s`` (2 s), then the worker stops 200 ms later: ≤ 2.2 s;

and then ends its controlled stop within the stop grace (``stop_grace_s``) and exits, its own files (its log and
``result.json``) naming the backend as the reason. The lower-level pieces are tested in
tests/backend/worker/test_pulse.py; this is the same path through every process at once.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

from backend.settings import WorkerSettings
from tests.backend.live_server import LiveServer, live_server, logged_at, wait_gone

SETTINGS = WorkerSettings()  # the server runs on the defaults, the figures docs/safety.md states
# A slow, long slide (0.2 m on the board, well within its reach): still sweeping when the backend goes.
SLIDE = {"duration_s": 40.0, "speed_m_s": 0.005}


def _worker_stops_by_itself(server: LiveServer, sig: signal.Signals) -> tuple[float, float, dict[str, Any]]:
    """Start a scan, send ``sig`` to the server mid-slide; seconds to the worker's stop and to its end, its result."""
    scan_id = server.start_scan()
    server.wait_for_job_state(scan_id, "slide")
    worker = server.worker()
    pulse = [p for p in server.tree() if "controller.worker.pulse" in p.command]
    assert len(pulse) == 1
    signalled_at, signalled_mono = time.time(), time.monotonic()
    os.kill(server.process.pid, sig)
    ended_mono = wait_gone(worker, timeout_s=SETTINGS.backend_patience_s + SETTINGS.stop_grace_s + 30)
    wait_gone(pulse[0], timeout_s=5.0)
    stopped_at, line = logged_at(server.scan_dir(scan_id) / "worker.log", r"controlled stop asked by the watchdog")
    result = json.loads((server.scan_dir(scan_id) / "result.json").read_text())
    print(
        f"{sig.name}: worker stop {1e3 * (stopped_at - signalled_at):.0f} ms, worker exit "
        f"{ended_mono - signalled_mono:.2f} s after the signal ({line})"
    )  # the figures docs/safety.md quotes
    return stopped_at - signalled_at, ended_mono - signalled_mono, {"line": line, **result}


def test_a_killed_backend_stops_the_robot_at_the_next_tick(tmp_path: Path) -> None:
    with live_server(tmp_path, "board", SLIDE) as server:
        tree = server.tree()  # the 3D scene too: nothing the dead backend started may outlive it
        stop_s, end_s, result = _worker_stops_by_itself(server, signal.SIGKILL)
        server.process.wait(10)
        for process in tree:
            wait_gone(process, timeout_s=5.0)
    assert "the backend closed the link" in result["line"], result["line"]
    assert result["completed"] is False and "the backend closed the link" in result["stop_reason"]
    # Seen as a death (the closed link), not waited out as 200 ms of silence; in wall-clock time, within the
    # limit docs/safety.md gives for a backend that went silent in any way. (The next tick itself may come late on
    # a busy machine: measured 233 ms after the kill with the load average at 14, most of it the loop's own lag.)
    assert stop_s <= SETTINGS.backend_patience_s + SETTINGS.backend_silence_s, f"stop {stop_s:.2f} s after the kill"
    assert end_s <= stop_s + SETTINGS.stop_grace_s, f"worker ended {end_s:.1f} s after the kill"


def test_a_frozen_backend_stops_the_robot_after_its_patience(tmp_path: Path) -> None:
    with live_server(tmp_path, "board", SLIDE) as server:
        try:
            stop_s, end_s, result = _worker_stops_by_itself(server, signal.SIGSTOP)
        finally:
            os.kill(server.process.pid, signal.SIGKILL)
            os.kill(server.process.pid, signal.SIGCONT)
            server.process.wait(10)
    assert "backend silent for" in result["line"], result["line"]
    assert result["completed"] is False and "backend silent for" in result["stop_reason"]
    limit_s = SETTINGS.backend_patience_s + SETTINGS.backend_silence_s  # docs/safety.md: ≤ 2.2 s after the freeze
    assert SETTINGS.backend_patience_s <= stop_s <= limit_s, f"stop {stop_s:.2f} s after the freeze: {result['line']}"
    assert end_s <= stop_s + SETTINGS.stop_grace_s, f"worker ended {end_s:.1f} s after the freeze"
