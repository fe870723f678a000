"""One control worker seen from the backend: the child process, its link, and heartbeats both ways.

Threads per worker: a *reader* (takes events off the link; telemetry goes straight to ``on_telemetry``, other
events into an ordered queue), a *dispatcher* (hands those events to ``on_event`` — database writes happen
here, never on the reader — and finally calls ``on_exit`` once), and a *pulse* (every ``heartbeat_s`` tells the
worker's pulse process that the backend lives, and kills a worker silent for ``worker_timeout_s`` or one that
overruns its stop grace). The heartbeat the worker watches comes from that pulse process
(``controller.worker.pulse``), which shares no GIL with the API's threads.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from backend.errors import WorkerError
from backend.settings import WorkerSettings
from controller.worker.link import Link, LinkClosed
from controller.worker.protocol import (
    EVENTS,
    PROTOCOL_VERSION,
    Abort,
    Done,
    Error,
    Hello,
    LiveFrame,
    Message,
    ProtocolError,
    Start,
    Stop,
    Telemetry,
    WorkerHeartbeat,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WorkerExit:
    """How a worker ended: its exit code, whether it reported ``Done``, and a sentence saying why."""

    returncode: int | None
    done: Done | None
    errors: tuple[Error, ...]
    reason: str
    loop_ran: bool = True  # its control loop ticked: it may have moved the robot (False: it never commanded it)


@dataclass
class _Status:
    last_heard: float = field(default_factory=time.monotonic)
    kill_reason: str | None = None
    done: Done | None = None
    errors: list[Error] = field(default_factory=list)
    hello: Hello | None = None
    running: bool = False  # the control loop has ticked (heartbeats with tick > 0, or any job event)
    launched_at: float = field(default_factory=time.monotonic)
    ticks: int = 0  # the loop's progress, from its heartbeats
    job_time_s: float = 0.0
    progressed_at: float = field(default_factory=time.monotonic)  # when the tick count last rose
    stop_from_job_time_s: float | None = None  # the job's own clock when a stop was asked


def _describe_exit(returncode: int | None, status: _Status) -> str:
    if status.kill_reason:
        return status.kill_reason
    if status.errors:
        return "; ".join(f"worker error ({e.kind}): {e.message}" for e in status.errors)
    if returncode is not None and returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"worker process was killed by {name} before the scan finished"
    if status.done is None:
        return f"worker process exited with code {returncode} before the scan finished"
    return "worker finished"


class WorkerProcess:
    def __init__(
        self,
        start: Start,
        settings: WorkerSettings,
        *,
        on_event: Callable[[WorkerProcess, Message], None],
        on_telemetry: Callable[[WorkerProcess, Telemetry | LiveFrame], None],
        on_exit: Callable[[WorkerProcess, WorkerExit], None],
        log_path: Path,
    ) -> None:
        self.start_command = start
        self.scan_id = start.scan_id
        self._settings = settings
        self._on_event, self._on_telemetry, self._on_exit = on_event, on_telemetry, on_exit
        self._log_path = log_path
        self._status = _Status()
        self._events: queue.SimpleQueue[Message | None] = queue.SimpleQueue()
        self._finished = threading.Event()
        self._proc: subprocess.Popen[bytes] | None = None
        self._pulse_proc: subprocess.Popen[bytes] | None = None
        self._alive_fd: int | None = None  # write end of the pulse's liveness pipe
        self._alive_lock = threading.Lock()  # never a write to a descriptor number that was closed and reused
        self._link: Link | None = None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc else None

    @property
    def finished(self) -> bool:
        return self._finished.is_set()

    def launch(self) -> None:
        """Spawn the process and hand it ``Start``; raises ``WorkerError`` if it can't be spawned."""
        parent, child = socket.socketpair()
        pulse_end, worker_pulse_end = socket.socketpair()
        alive_read, alive_write = os.pipe()
        self._log_path.parent.mkdir(parents=True, exist_ok=True)
        python = self._settings.python or sys.executable
        worker_command = [python, "-m", "controller.worker", "--fd", str(child.fileno())]
        worker_command += ["--pulse-fd", str(worker_pulse_end.fileno())]
        pulse_command = [python, "-m", "controller.worker.pulse", "--worker-fd", str(pulse_end.fileno())]
        pulse_command += ["--backend-fd", str(alive_read), "--period-s", str(self._settings.heartbeat_s)]
        pulse_command += ["--patience-s", str(self._settings.backend_patience_s)]
        try:
            with self._log_path.open("ab") as log_file:
                self._proc = subprocess.Popen(
                    worker_command,
                    pass_fds=[child.fileno(), worker_pulse_end.fileno()],
                    stdin=subprocess.DEVNULL,
                    stdout=log_file,
                    stderr=log_file,
                    start_new_session=True,  # a Ctrl-C meant for the backend must not hit the robot's worker
                )
                self._pulse_proc = subprocess.Popen(
                    pulse_command,
                    pass_fds=[pulse_end.fileno(), alive_read],
                    stdin=subprocess.DEVNULL,
                    stdout=log_file,
                    stderr=log_file,
                    start_new_session=True,
                )
        except OSError as e:
            parent.close()
            os.close(alive_write)
            if self._proc is not None:
                self._proc.kill()
            raise WorkerError(f"could not start a control worker with {python!r}: {e}") from e
        finally:
            child.close()
            worker_pulse_end.close()
            pulse_end.close()
            os.close(alive_read)
        os.set_blocking(alive_write, False)  # a stuck pulse must never block the backend's thread
        self._alive_fd = alive_write
        self._link = Link(parent, EVENTS)
        self._status.last_heard = self._status.launched_at = time.monotonic()
        self._link.send(self.start_command)
        for target, name in ((self._read, "reader"), (self._dispatch, "dispatcher"), (self._pulse, "pulse")):
            threading.Thread(target=target, name=f"worker-{self.scan_id}-{name}", daemon=True).start()

    # commands ------------------------------------------------------------------------------------------------------

    def request_stop(self, reason: str, abort: bool) -> None:
        """Controlled stop (``abort`` only changes how the outcome is recorded). Never blocks for long."""
        if self._status.stop_from_job_time_s is None:  # the first stop starts the grace; later ones don't renew it
            self._status.stop_from_job_time_s = self._status.job_time_s
        link = self._link
        if link is None:
            return
        with contextlib.suppress(LinkClosed):  # the worker is already gone; its exit is being handled
            link.send(Abort(reason) if abort else Stop(reason))

    def kill(self, reason: str) -> None:
        if self._status.kill_reason is None:
            self._status.kill_reason = reason
        if self._proc is not None and self._proc.poll() is None:
            log.warning("killing worker of scan %s: %s", self.scan_id, reason)
            self._proc.kill()

    def wait(self, timeout_s: float) -> bool:
        return self._finished.wait(timeout_s)

    # threads -------------------------------------------------------------------------------------------------------

    def _read(self) -> None:
        assert self._link is not None
        try:
            for message in self._link.receive():
                self._status.last_heard = time.monotonic()
                if isinstance(message, Telemetry | LiveFrame):  # live data: straight to the hub, never queued
                    self._status.running = True
                    self._on_telemetry(self, message)
                    continue
                if isinstance(message, WorkerHeartbeat):
                    self._status.running = self._status.running or message.tick > 0
                    if message.tick > self._status.ticks:
                        self._status.ticks, self._status.progressed_at = message.tick, self._status.last_heard
                    self._status.job_time_s = max(self._status.job_time_s, message.time_s)
                    continue
                if isinstance(message, Hello):
                    self._status.hello = message
                    if message.protocol != PROTOCOL_VERSION:
                        self.kill(f"worker speaks protocol {message.protocol}, the backend {PROTOCOL_VERSION}")
                elif isinstance(message, Done):
                    self._status.done = message
                    self._status.running = True
                elif isinstance(message, Error):
                    self._status.errors.append(message)
                self._events.put(message)
        except ProtocolError as e:
            self.kill(f"worker sent an invalid message: {e}")
        except Exception:  # a bug in a callback must not leave the worker unsupervised
            log.exception("worker %s reader failed", self.scan_id)
            self.kill("backend error while reading the worker's messages")
        finally:
            self._events.put(None)

    def _dispatch(self) -> None:
        while True:
            message = self._events.get()
            if message is None:
                break
            try:
                self._on_event(self, message)
            except Exception:
                log.exception("handling %s from worker %s failed", message.TYPE, self.scan_id)
        returncode = self._reap()
        info = WorkerExit(
            returncode,
            self._status.done,
            tuple(self._status.errors),
            _describe_exit(returncode, self._status),
            loop_ran=self._status.running,
        )
        try:
            self._on_exit(self, info)
        except Exception:
            log.exception("handling the exit of worker %s failed", self.scan_id)
        finally:
            self._finished.set()

    def _reap(self) -> int | None:
        assert self._proc is not None and self._link is not None
        self._link.close()
        try:
            return self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.kill("worker closed its link but did not exit")
            return self._proc.wait()
        finally:
            self._end_pulse()

    def _end_pulse(self) -> None:
        """Close the liveness pipe: the pulse process sees its end and exits (killed if it does not)."""
        with self._alive_lock:
            fd, self._alive_fd = self._alive_fd, None
            if fd is not None:
                os.close(fd)
        if self._pulse_proc is not None:
            try:
                self._pulse_proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._pulse_proc.kill()
                self._pulse_proc.wait()

    def _pulse(self) -> None:
        period = self._settings.heartbeat_s
        last_sent = time.monotonic()
        while not self._finished.wait(period):
            with self._alive_lock:
                if self._alive_fd is None:
                    return
                with contextlib.suppress(OSError):  # full (BlockingIOError): the pulse has plenty of news already
                    os.write(self._alive_fd, b".")
            now = time.monotonic()
            if now - last_sent > 0.5 * self._settings.backend_silence_s:
                # Half the worker's patience gone between two beats: this process was starved (CPU, GIL).
                log.warning(
                    "liveness beat to worker %s's pulse came %.0f ms after the last one (the pulse bridges up to %g s)",
                    self.scan_id,
                    1e3 * (now - last_sent),
                    self._settings.backend_patience_s,
                )
            last_sent = now
            self._judge(now)

    def _judge(self, now: float) -> None:
        """Dead, hung or merely slow. The worker's beat comes from a thread of its own: silence means the process
        is dead or frozen. Its progress (ticks) says whether the loop moves on: on a busy machine it may crawl
        (a simulated scan waits for its renderer and detector), which slows the scan down and is never a reason
        to kill it; no tick at all for ``stall_timeout_s`` is a hung job. A stop's grace is counted on the job's
        own clock, so that a stop that crawls on a busy machine still gets its 15 s of retract."""
        status, settings = self._status, self._settings
        silent_s = now - status.last_heard
        if not status.running and now - status.launched_at > settings.startup_timeout_s:
            self.kill(f"worker did not start its control loop within {settings.startup_timeout_s:g} s")
        elif status.running and silent_s > settings.worker_timeout_s:
            self.kill(f"worker silent for {silent_s:.1f} s (limit {settings.worker_timeout_s:g} s)")
        elif silent_s > settings.startup_timeout_s:
            self.kill(f"worker silent for {silent_s:.1f} s while starting")
        elif status.running and now - status.progressed_at > settings.stall_timeout_s:
            stalled_s = now - status.progressed_at
            self.kill(f"worker made no progress for {stalled_s:.1f} s (limit {settings.stall_timeout_s:g} s)")
        if status.stop_from_job_time_s is not None:
            stopping_s = status.job_time_s - status.stop_from_job_time_s
            if stopping_s > settings.stop_grace_s:
                self.kill(
                    f"worker did not finish its controlled stop within {settings.stop_grace_s:g} s of its own clock"
                )
