"""The worker's heartbeat from its pulse process: beats while the backend lives (also while it is merely slow),
stops beating when the backend is frozen past its patience, and ends at once when the backend or the worker is gone."""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from controller.worker.link import Link
from controller.worker.protocol import COMMANDS, Heartbeat
from controller.worker.pulse import run

PERIOD_S = 0.02
PATIENCE_S = 0.5


@dataclass
class Pulse:
    beats: list[float]
    alive_fd: int | None
    thread: threading.Thread
    exit_code: list[int]
    worker_end: socket.socket

    def backend_writes(self, seconds: float) -> None:
        """The backend's liveness byte every period, for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            assert self.alive_fd is not None
            os.write(self.alive_fd, b".")
            time.sleep(PERIOD_S)

    def backend_dies(self) -> None:
        assert self.alive_fd is not None
        os.close(self.alive_fd)
        self.alive_fd = None

    def worker_exits(self) -> None:
        with contextlib.suppress(OSError):
            self.worker_end.shutdown(socket.SHUT_RDWR)  # as the worker process's exit closes its end
        self.worker_end.close()

    def beats_between(self, start: float, end: float) -> int:
        return sum(start <= t < end for t in self.beats)


@pytest.fixture
def pulse() -> Iterator[Pulse]:
    to_worker, worker_end = socket.socketpair()
    alive_read, alive_write = os.pipe()
    beats: list[float] = []
    exit_code: list[int] = []

    def listen() -> None:
        for message in Link(worker_end, COMMANDS).receive():
            assert isinstance(message, Heartbeat)
            beats.append(time.monotonic())

    threading.Thread(target=listen, daemon=True).start()

    def beat() -> None:
        try:
            exit_code.append(run(to_worker, alive_read, PERIOD_S, PATIENCE_S))
        finally:
            to_worker.close()  # as the process's exit closes it
            os.close(alive_read)

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    fixture = Pulse(beats, alive_write, thread, exit_code, worker_end)
    yield fixture
    if fixture.alive_fd is not None:
        fixture.backend_dies()
    thread.join(10)


def test_it_beats_while_the_backend_lives_and_bridges_a_stall_shorter_than_its_patience(pulse: Pulse) -> None:
    pulse.backend_writes(0.5)
    stall_start = time.monotonic()
    time.sleep(0.6 * PATIENCE_S)  # the backend stalls (starved), for less than the patience
    stall_end = time.monotonic()
    pulse.backend_writes(0.3)
    # The beat went on through the stall (at 20 ms a beat: 15 expected, 3 if this machine is very busy).
    assert pulse.beats_between(stall_start, stall_end) >= 3
    assert len(pulse.beats) >= 10


def test_a_backend_frozen_past_its_patience_gets_no_more_beats(pulse: Pulse) -> None:
    pulse.backend_writes(0.3)
    frozen_at = time.monotonic()
    time.sleep(PATIENCE_S + 0.5)
    assert pulse.beats_between(frozen_at + PATIENCE_S + 0.1, time.monotonic()) == 0
    assert pulse.thread.is_alive()  # not gone: frozen, and the worker's 200 ms run out


def test_a_dead_backend_ends_the_pulse_at_once(pulse: Pulse) -> None:
    pulse.backend_writes(0.2)
    died_at = time.monotonic()
    pulse.backend_dies()
    pulse.thread.join(2.0)
    assert not pulse.thread.is_alive() and pulse.exit_code == [0]
    assert time.monotonic() - died_at < 1.0


def test_a_worker_gone_while_the_backend_is_frozen_ends_the_pulse(pulse: Pulse) -> None:
    """Frozen backend: the pulse holds its beats back, so no failed send tells it the worker has ended; it must
    notice the worker's socket closing by itself (it outlived its worker until the backend resumed or died)."""
    pulse.backend_writes(0.2)
    time.sleep(PATIENCE_S + 0.2)  # the backend frozen: no beats go out any more
    exited_at = time.monotonic()
    pulse.worker_exits()
    pulse.thread.join(2.0)
    assert not pulse.thread.is_alive() and pulse.exit_code == [0]
    assert time.monotonic() - exited_at < 1.0
