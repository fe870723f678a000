"""One worker per robot, enforced on the robot's side of the backend: an exclusive OS lock on a file per robot.

The backend's database already refuses a second active scan or teach session on a robot, but a database only
knows what its backend wrote. A worker outlives a backend that was killed (it notices the silence, lifts off and
retracts by itself, which takes seconds), and a restarted backend may start a new scan on the same arm meanwhile.
The lease closes that gap: a worker takes the robot's lock before it builds anything that can move the arm and
holds it until its process ends. The kernel releases it then, whatever the end (exit, crash, SIGKILL), so a lease
cannot be left behind; a second worker for the same robot waits for it, then refuses to start.

``flock`` locks belong to the open file description: a child process the worker spawns (the detector, the
simulated scanner) does not inherit the file, so it does not prolong the lease.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from controller.errors import ControllerError


class RobotLeaseHeld(ControllerError):
    """Another live process drives this robot."""


class RobotLease:
    """The exclusive lock of one robot's lease file (``…/robot-<id>.lock``); the holder's pid is written in it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, wait_s: float, poll_s: float = 0.05) -> None:
        """Take the lease, waiting up to ``wait_s`` for a holder to end; ``RobotLeaseHeld`` naming it otherwise."""
        if self._fd is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = _holder(fd)
                    os.close(fd)
                    raise RobotLeaseHeld(
                        f"the robot is still driven by another worker (pid {holder}, lease {self.path}); it ends "
                        f"its stop and retract by itself; waited {wait_s:g} s, try again when it has"
                    ) from None
                time.sleep(poll_s)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        os.close(fd)  # closing the only descriptor of the open file releases the lock


def _holder(fd: int) -> str:
    """The pid the holder wrote, or "unknown" (it may have taken the lock and not yet written)."""
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        return "unknown"
    return text or "unknown"


def lease_holder(path: Path) -> int | None:
    """The pid of the live process holding the lease at ``path``, or None if the lease is free (or never taken).

    For a supervisor that finds a worker left over from a backend that died: it takes the lock for an instant and
    lets go at once (a worker starting meanwhile waits its ``lease_wait_s`` for it). A holder that has not yet
    written its pid reads as 0.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            text = _holder(fd)
            return int(text) if text.isdigit() else 0
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
