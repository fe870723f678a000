"""A spawned helper process fed by a request queue and answering on a result queue.

Used for the work that must never run inside a control tick: spinous-process detection (``controller.scan``) and
the simulated probe's rendering (``controller.world``). Spawned, not forked, so it shares no PyBullet or torch
state with the control process.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import queue
import threading
import time
from typing import Any

from controller.errors import ControllerError

EXIT_PARENT_GONE = 70  # a child that ended because the process it served is gone


def _end_with_parent() -> None:
    """End this (spawned) process as soon as its parent has: a worker killed mid-scan must not leave its renderer
    and detector (hundreds of MB each) running for good. ``parent_process().sentinel`` is the parent's end of the
    spawn pipe, which the kernel closes however the parent ends (exit, crash, SIGKILL); a thread waits on it. Not
    ``PR_SET_PDEATHSIG``: that follows the parent's *thread* that spawned the child, not the process."""
    parent = mp.parent_process()
    if parent is None or parent.sentinel is None:
        return

    def watch(sentinel: int) -> None:
        mp.connection.wait([sentinel])
        os._exit(EXIT_PARENT_GONE)  # no clean-up to run: whatever it was computing is for nobody now

    threading.Thread(target=watch, args=(parent.sentinel,), name="parent-watch", daemon=True).start()


def _child_main(target: Any, *args: Any) -> None:
    _end_with_parent()
    target(*args)


class ChildProcess:
    """A spawned worker process fed by a request queue and answering on a result queue (shared by the detection
    pipeline and the simulated probe): start without waiting, ``ready`` without blocking, and every wait polls
    so that a dead child is noticed at once rather than after the timeout."""

    def __init__(self, target: Any, args: tuple[Any, ...], what: str, startup_timeout_s: float = 120.0) -> None:
        self._target, self._args, self.what = target, args, what
        self._startup_timeout_s = startup_timeout_s
        self._context = mp.get_context("spawn")
        self._process: Any = None
        self._ready = False

    def start(self) -> None:
        self.requests = self._context.Queue()
        self.results = self._context.Queue()
        self._process = self._context.Process(
            target=_child_main, args=(self._target, *self._args, self.requests, self.results), daemon=True
        )
        self._process.start()
        self._started_at = time.monotonic()

    def ready(self, error: type[ControllerError]) -> bool:
        """The timeout is wall-clock time: it is about a process starting, not about the simulated scan."""
        if self._ready:
            return True
        try:
            kind, payload = self.results.get_nowait()
        except queue.Empty:
            if self._process is None or not self._process.is_alive():
                raise error(f"the {self.what} process exited while starting") from None
            if time.monotonic() - self._started_at > self._startup_timeout_s:
                self.close()
                raise error(f"the {self.what} process did not start within {self._startup_timeout_s:.0f} s") from None
            return False
        if kind != "ready":
            self.close()
            raise error(f"the {self.what} process did not start: {payload}")
        self._ready = True
        return True

    def get(self, timeout_s: float, error: type[ControllerError]) -> tuple[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                item: tuple[str, Any] = self.results.get(timeout=min(0.5, max(0.0, deadline - time.monotonic())))
                return item
            except queue.Empty:
                if self._process is None or not self._process.is_alive():
                    code = None if self._process is None else self._process.exitcode
                    raise error(f"the {self.what} process has exited (code {code})") from None
                if time.monotonic() >= deadline:
                    raise error(f"no answer from the {self.what} process within {timeout_s:.0f} s") from None

    def get_nowait(self) -> tuple[str, Any] | None:
        try:
            item: tuple[str, Any] = self.results.get_nowait()
            return item
        except queue.Empty:
            return None

    def close(self) -> None:
        if self._process is None:
            return
        try:
            self.requests.put(None)
            self._process.join(timeout=5)
        finally:
            if self._process.is_alive():
                self._process.kill()
            self._process = None
