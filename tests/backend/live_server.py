"""A real ``sonospine serve`` in a process of its own, for the tests that kill, freeze or stop it.

The server runs on its own SQLite database and data folder; the test talks to it over HTTP as the console does
(``cli.bench_soak.Console``) and reads its process tree from ``/proc`` (``cli.processes``)."""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import re
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cli.bench_soak import Console, seed_users, start_server
from cli.processes import ProcessInfo, descendants, read_process
from tests.backend.helpers import wait_for


@dataclass
class LiveServer:
    process: subprocess.Popen[bytes]
    console: Console
    patient_id: int
    robot_id: int
    artifacts: Path

    def start_scan(self) -> int:
        body = {"patient_id": self.patient_id, "robot_id": self.robot_id, "target_force_n": 12.0}
        created = self.console.clinician.post("/scans", json=body)
        assert created.status_code == 201, created.text
        scan_id = int(created.json()["id"])
        started = self.console.clinician.post(f"/scans/{scan_id}/start")
        assert started.status_code == 200, started.text
        return scan_id

    def wait_for_job_state(self, scan_id: int, job_state: str, timeout_s: float = 180.0) -> None:
        def reached() -> bool:
            scan = self.console.scan(scan_id)
            assert scan["state"] not in ("done", "aborted"), (scan["state"], scan["abort_reason"])
            return any(e["kind"] == "state" and e["state"] == job_state for e in scan["events"])

        wait_for(reached, timeout_s, f"scan {scan_id}'s job to reach {job_state!r}")

    def tree(self) -> list[ProcessInfo]:
        return descendants(self.process.pid)

    def worker(self) -> ProcessInfo:
        """The scan's control worker (``python -m controller.worker``, not its pulse)."""
        workers = [p for p in self.tree() if re.search(r"-m controller\.worker( |$)", p.command)]
        assert len(workers) == 1, [p.command for p in self.tree()]
        return workers[0]

    def scan_dir(self, scan_id: int) -> Path:
        return self.artifacts / "scans" / str(scan_id)


@contextlib.contextmanager
def live_server(workdir: Path, scan_job: str, job_params: dict[str, Any]) -> Iterator[LiveServer]:
    (workdir / "data").mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{workdir / 'data' / 'sonospine.db'}"
    secret = uuid.uuid4().hex * 2
    tokens = seed_users(url, secret)
    process, base = start_server(url, workdir, secret, scan_job, job_params)
    console = Console(base, tokens)
    try:
        patient_id, robot_id = console.setup()
        yield LiveServer(process, console, patient_id, robot_id, workdir / "data" / "artifacts")
    finally:
        console.close()
        if process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(process.pid, signal.SIGCONT)  # a frozen server could not act on SIGTERM
            process.terminate()
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(10)


def gone(process: ProcessInfo) -> bool:
    current = read_process(process.pid)
    return current is None or current.key != process.key


def wait_gone(process: ProcessInfo, timeout_s: float) -> float:
    """Wait until ``process`` has ended; the time.monotonic() at which it was first seen gone."""
    deadline = time.monotonic() + timeout_s
    while not gone(process):
        if time.monotonic() > deadline:
            raise AssertionError(f"pid {process.pid} ({process.command[:80]}) still alive after {timeout_s:g} s")
        time.sleep(0.01)
    return time.monotonic()


LOG_LINE = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d),(\d{3}) worker \w+ (.*)$")


def logged_at(log: Path, pattern: str) -> tuple[float, str]:
    """The wall-clock time (``time.time()`` scale) and text of the first line of a worker log matching ``pattern``."""
    for line in log.read_text(errors="replace").splitlines():
        match = LOG_LINE.match(line)
        if match and re.search(pattern, match.group(3)):
            local = dt.datetime.strptime(match.group(1), "%Y-%m-%d %H:%M:%S")  # logging's asctime: local time
            return local.timestamp() + int(match.group(2)) / 1000, match.group(3)
    raise AssertionError(f"no line matching {pattern!r} in {log}:\n{log.read_text(errors='replace')[-3000:]}")
