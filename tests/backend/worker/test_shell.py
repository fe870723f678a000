"""The worker shell around a job: backend silence, stop requests, telemetry that never blocks the loop.

The first tests run the shell in-process on a socket pair with a clock that the job advances by one ``dt``
per tick, so the timing rules are checked exactly, not against the wall clock.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from controller.job import JobTick
from controller.worker.link import Link
from controller.worker.outbox import Outbox
from controller.worker.protocol import (
    COMMANDS,
    EVENTS,
    Done,
    Heartbeat,
    Message,
    SafetyNotice,
    Start,
    StateChanged,
    Stop,
    WorkerHeartbeat,
)
from controller.worker.shell import EXIT_OK, WorkerShell
from controller.worker.spawn import spawn_worker
from controller.worker.testing import HoldJob


class JobClock:
    """Simulated time: advanced by the job, one dt per tick."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class ClockedHoldJob(HoldJob):
    clock: JobClock

    def step(self) -> JobTick:
        self.clock.now += self.dt_s
        return super().step()


class Harness:
    def __init__(self, tmp_path: Path, job: HoldJob, clock: JobClock | None = None) -> None:
        backend_sock, worker_sock = socket.socketpair()
        self.backend = Link(backend_sock, EVENTS)
        self.tmp_path = tmp_path
        self.events: list[Message] = []
        kwargs: dict[str, Any] = {"clock": clock} if clock is not None else {}
        self.shell = WorkerShell(Link(worker_sock, COMMANDS), lambda name, params: job, **kwargs)
        self.exit_code: int | None = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._runner = threading.Thread(target=self._run, daemon=True)

    def _read(self) -> None:
        for message in self.backend.receive():
            self.events.append(message)

    def _run(self) -> None:
        self.exit_code = self.shell.run()

    def start(self, realtime: bool = False, backend_silence_s: float = 0.2) -> None:
        self._reader.start()
        start = Start(
            scan_id=1,
            job="hold",
            params={},
            artifact_dir=str(self.tmp_path),
            realtime=realtime,
            backend_silence_s=backend_silence_s,
        )
        self.backend.send(start)
        self._runner.start()

    def join(self) -> None:
        self._runner.join(60)
        self._reader.join(60)
        assert self.exit_code is not None, "worker shell did not finish"

    def of(self, kind: type[Message]) -> list[Any]:
        return [e for e in self.events if isinstance(e, kind)]


def test_a_silent_backend_makes_the_worker_stop_by_itself_within_200_ms(tmp_path: Path) -> None:
    clock = JobClock()
    dt_s = 1 / 64  # exact in binary, so the tick at which 200 ms is passed is exact too
    job = ClockedHoldJob(ticks=10_000, dt_s=dt_s, retract_ticks=5)
    job.clock = clock
    harness = Harness(tmp_path, job, clock)
    harness.start()  # the Start command is the last thing the backend ever says
    harness.join()

    notice = harness.of(SafetyNotice)[0]
    assert notice.kind == "backend_silent"
    # Heard at t=0; after tick 13 (t = 203.125 ms) the silence exceeds 200 ms, and before tick 14 the worker
    # asks its job to stop: at most one tick (15.6 ms) past the limit.
    assert notice.data["silent_ms"] == 13 * dt_s * 1e3
    assert 200.0 < notice.data["silent_ms"] <= 200.0 + dt_s * 1e3
    done = harness.of(Done)[0]
    assert done.result["stopped"] is True and "backend silent for 203 ms" in done.stop_reason
    assert done.result["ticks"] == 13 + 1 + 5  # tick 14 sees the stop, then five retract ticks
    states = [e.state for e in harness.of(StateChanged)]
    assert states == ["hold", "retract", "done"]
    assert harness.exit_code == EXIT_OK


def test_a_worker_process_keeps_running_on_heartbeats_and_stops_when_they_end(tmp_path: Path) -> None:
    """The real process on real time: the wiring. (The exact 200 ms bound is the previous test's, on a clock
    that cannot stall; here a 1 s limit keeps a loaded CI machine from stalling the heartbeats past it.)"""
    worker = spawn_worker()
    link, proc, events = worker.link, worker.process, worker.events
    params = {"ticks": 1_000_000, "dt_s": 0.01}
    link.send(
        Start(scan_id=1, job="hold", params=params, artifact_dir=str(tmp_path), realtime=True, backend_silence_s=1.0)
    )
    # Heartbeats every 50 ms until the loop has run 100 ticks (1 s of job time). Counted in the worker's ticks, not
    # in the test's seconds: on a loaded machine the process may take seconds to import and start its loop, and
    # a fixed 2 s window then saw too few ticks although nothing was wrong.
    started = time.monotonic()
    seq, ticks = 0, 0
    while ticks <= 100 and time.monotonic() - started < 60.0:
        link.send(Heartbeat(seq))
        seq += 1
        time.sleep(0.05)
        ticks = max((e.tick for e in list(events) if isinstance(e, WorkerHeartbeat)), default=0)
    assert not [e for e in events if isinstance(e, SafetyNotice | Done)], "stopped although the backend spoke"
    assert ticks > 100, f"the loop ran {ticks} ticks in 60 s of heartbeats"
    assert proc.wait(30) == EXIT_OK  # silence from here on
    worker.close()  # every event read
    notice = next(e for e in events if isinstance(e, SafetyNotice))
    assert notice.kind == "backend_silent" and notice.data["limit_ms"] == 1000.0 and notice.data["silent_ms"] > 1000.0
    done = next(e for e in events if isinstance(e, Done))
    assert done.result["stopped"] is True and done.stop_reason.startswith("backend silent for")


def test_a_stop_command_is_a_controlled_stop(tmp_path: Path) -> None:
    job = HoldJob(ticks=100_000, dt_s=0.002, retract_ticks=3)
    harness = Harness(tmp_path, job)
    harness.start(realtime=True, backend_silence_s=5.0)  # here the stop must come from the command, not silence
    for seq in range(1, 6):
        harness.backend.send(Heartbeat(seq))
        threading.Event().wait(0.02)
    harness.backend.send(Stop("clinician pressed stop"))
    for seq in range(6, 50):  # keep talking so the watchdog is not what stops it
        if harness.exit_code is not None:
            break
        harness.backend.send(Heartbeat(seq))
        threading.Event().wait(0.02)
    harness.join()
    done = harness.of(Done)[0]
    assert done.stop_reason == "clinician pressed stop" and done.result["stop_reason"] == "clinician pressed stop"
    assert not harness.of(SafetyNotice)
    assert harness.of(WorkerHeartbeat), "the worker sends heartbeats of its own"
    assert {a.name for a in done.artifacts} == {"telemetry.csv", "result.json"}
    assert not list(tmp_path.glob("*.partial"))  # finished names only


def test_telemetry_never_blocks_the_loop_when_the_link_stalls() -> None:
    backend_sock, worker_sock = socket.socketpair()  # nobody ever reads backend_sock
    worker_sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    outbox = Outbox(Link(worker_sock, COMMANDS), telemetry_capacity=16)
    outbox.start()
    tick = JobTick(time_s=0.0, state="sweep", force_n=10.0, target_force_n=10.0, T_world_probe=np.eye(4))
    for _ in range(50_000):
        outbox.offer_telemetry(tick)  # would hang here if it waited for the link
    assert outbox.dropped > 40_000
    assert len(outbox._telemetry) <= 16
    backend_sock.close()
    worker_sock.close()


def test_a_backend_that_goes_away_stops_the_job(tmp_path: Path) -> None:
    """The backend process dies: its end of the link closes, and the worker stops and retracts by itself."""
    job = HoldJob(ticks=100_000, dt_s=0.002, retract_ticks=3)
    harness = Harness(tmp_path, job)
    harness.start(realtime=True, backend_silence_s=5.0)  # silence alone would take 5 s
    time.sleep(0.1)
    harness.backend._sock.shutdown(socket.SHUT_WR)  # what the kernel does when the backend's process exits
    harness.join()
    done = harness.of(Done)[0]
    assert done.result["stopped"] is True and done.stop_reason.startswith("the backend closed the link")
