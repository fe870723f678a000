"""A spawned helper process fed by a request queue and answering on a result queue.

Used for the work that must never run inside a control tick: spinous-process detection (``controller.scan``) and
the simulated probe's rendering (``controller.world``). Spawned, not forked, so it shares no PyBullet or torch
state with the control process.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import time
from typing import Any

from controller.errors import ControllerError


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
            target=self._target, args=(*self._args, self.requests, self.results), daemon=True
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
