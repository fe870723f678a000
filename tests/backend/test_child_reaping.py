"""Child processes are reaped on every exit path (issue 16: "a killed worker's imaging child, ≈ 390 MB, stayed
alive after the server itself shut down").

A real ``sonospine serve`` runs the full scan job on a simulated patient: its worker spawns the ultrasound
renderer and the spinous-process detection (``controller.child_process``), and the backend gives it a pulse
process (``controller.worker.pulse``). The process tree is read from ``/proc``, never from the server's account:

- ``SIGKILL`` of the worker mid-scan: within a few seconds nothing it or the backend started for it still runs;
- a normal server shutdown (``SIGTERM``) during a scan: after the server's exit no process it started still runs.
"""

from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path

import pytest

from cli.processes import ProcessInfo, still_alive
from cli.scan import DEFAULT_PHANTOM_SPEC, prepare_phantom
from tests.backend.helpers import wait_for
from tests.backend.live_server import LiveServer, live_server

REAPED_WITHIN_S = 5.0  # "a few seconds": the children notice their parent's end on their own


@pytest.fixture(scope="module")
def phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return prepare_phantom(DEFAULT_PHANTOM_SPEC, tmp_path_factory.mktemp("patient"))


def _scan_with_children(server: LiveServer) -> tuple[int, ProcessInfo, list[ProcessInfo]]:
    """Start a scan and wait until its worker has spawned its imaging children; the worker and everything below it
    and beside it (its pulse)."""
    scan_id = server.start_scan()
    worker = wait_for(lambda: _worker_or_none(server), 120, "the scan's worker")

    def spawned() -> list[ProcessInfo] | None:
        scan = server.console.scan(scan_id)
        assert scan["state"] not in ("done", "aborted"), scan["abort_reason"]
        below = [p for p in server.tree() if p.sid == worker.sid and p.pid != worker.pid]
        return below if sum("multiprocessing" in p.command for p in below) >= 2 else None

    children = wait_for(spawned, 180, "the renderer and detection processes")
    pulse = [p for p in server.tree() if "controller.worker.pulse" in p.command]
    assert len(pulse) == 1
    return scan_id, worker, children + pulse


def _worker_or_none(server: LiveServer) -> ProcessInfo | None:
    try:
        return server.worker()
    except AssertionError:
        return None


def _alive_after(known: list[ProcessInfo], sessions: set[int], timeout_s: float) -> list[ProcessInfo]:
    with contextlib.suppress(AssertionError):  # timed out: the caller names what is left
        wait_for(lambda: not still_alive(known, sessions), timeout_s, "the processes to end")
    return still_alive(known, sessions)


def test_a_killed_worker_leaves_no_child_behind(tmp_path: Path, phantom_dir: Path) -> None:
    job = {"phantom_dir": str(phantom_dir), "speed_mm_s": 6.0}
    with live_server(tmp_path, "scan", job) as server:
        scan_id, worker, others = _scan_with_children(server)
        os.kill(worker.pid, signal.SIGKILL)
        left = _alive_after([worker, *others], {worker.sid}, REAPED_WITHIN_S)
        assert not left, [f"{p.pid} {p.command[:120]}" for p in left]
        scan = wait_for(
            lambda: (s := server.console.scan(scan_id))["state"] in ("done", "aborted") and s, 30, "the scan's end"
        )
        assert scan["state"] == "aborted" and "SIGKILL" in scan["abort_reason"]


def test_a_server_shutdown_during_a_scan_leaves_no_child_alive(tmp_path: Path, phantom_dir: Path) -> None:
    job = {"phantom_dir": str(phantom_dir), "speed_mm_s": 6.0}
    with live_server(tmp_path, "scan", job) as server:
        _, worker, others = _scan_with_children(server)
        everything = server.tree()  # the worker, its children, its pulse, the 3D scene
        sessions = {p.sid for p in everything} - {os.getsid(0)}  # theirs, not the test's (the server is in it)
        server.process.terminate()
        # uvicorn shuts down gracefully, then re-raises the SIGTERM it caught: the exit status says so
        assert server.process.wait(60) in (0, -signal.SIGTERM)
        left = _alive_after([*everything, worker, *others], sessions, REAPED_WITHIN_S)
        assert not left, [f"{p.pid} {p.command[:120]}" for p in left]
