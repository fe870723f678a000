"""One worker per robot on the robot's side: a worker left from a backend that died holds the robot's lease until
its process ends, however it ends, and a second worker for that robot builds nothing while it is held."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from controller.job import ControlJob
from controller.worker.lease import RobotLease, RobotLeaseHeld
from controller.worker.link import Link
from controller.worker.protocol import COMMANDS, EVENTS, Error, Message, Start
from controller.worker.shell import EXIT_ROBOT_BUSY, WorkerShell

HOLDER = """
import sys, time
from pathlib import Path
from controller.worker.lease import RobotLease
RobotLease(Path(sys.argv[1])).acquire(wait_s=5.0)
print("held", flush=True)
time.sleep(120)
"""


@pytest.fixture
def holder(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], Path]]:
    """Another process that took the robot's lease (a worker left from before), still alive."""
    path = tmp_path / "leases" / "robot-1.lock"
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    yield proc, path
    proc.kill()
    proc.wait(10)


def test_a_held_lease_is_refused_with_its_holder_and_freed_when_the_holder_is_killed(
    holder: tuple[subprocess.Popen[str], Path],
) -> None:
    proc, path = holder
    lease = RobotLease(path)
    with pytest.raises(RobotLeaseHeld, match=f"pid {proc.pid}"):
        lease.acquire(wait_s=0.3)
    assert not lease.held
    proc.send_signal(signal.SIGKILL)  # no clean-up of its own: the kernel releases the lock
    proc.wait(10)
    lease.acquire(wait_s=5.0)
    assert lease.held and path.read_text().strip() == str(os.getpid())
    lease.release()
    again = RobotLease(path)
    again.acquire(wait_s=0.0)  # released means released
    again.release()


def test_a_worker_whose_robot_is_leased_builds_nothing_and_says_why(
    tmp_path: Path, holder: tuple[subprocess.Popen[str], Path]
) -> None:
    proc, path = holder
    built: list[str] = []

    def make_job(name: str, params: dict[str, object]) -> ControlJob:
        built.append(name)
        raise AssertionError("the job must not be built while another worker drives the robot")

    backend_sock, worker_sock = socket.socketpair()
    backend = Link(backend_sock, EVENTS)
    events: list[Message] = []
    reader = threading.Thread(target=lambda: events.extend(backend.receive()), daemon=True)
    reader.start()
    shell = WorkerShell(Link(worker_sock, COMMANDS), make_job)
    backend.send(
        Start(scan_id=2, job="hold", params={}, artifact_dir=str(tmp_path), robot_lease=str(path), lease_wait_s=0.5)
    )
    assert shell.run() == EXIT_ROBOT_BUSY
    reader.join(10)
    errors = [e for e in events if isinstance(e, Error)]
    assert built == [] and len(errors) == 1
    assert errors[0].kind == "robot_busy" and f"pid {proc.pid}" in errors[0].message
    backend.close()
