"""The double's FT300: the sensor's serial side on a pseudo-terminal, so the FT300 driver opens it as a port.

It behaves as the sensor does (docs/xarm.md, "FT300 stream protocol"): it answers the Modbus request writing
0x0200 to register 410 with its echo and then streams 16-byte frames at ``rate_hz`` (100 Hz); a burst of 0xFF
stops the stream. The frames carry the box's simulated sensor reading, quantised to the sensor's counts.
``kill()`` makes it a dead sensor (silent, request or not), for fault drills.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty
from collections.abc import Callable

import numpy as np

from controller.robots.ft300.protocol import (
    FORCE_N_PER_COUNT,
    REGISTER_STREAM_OUTPUT,
    STREAM_ON_VALUE,
    TORQUE_NM_PER_COUNT,
    encode_frame,
    write_register_echo,
    write_register_request,
)
from controller.types import FloatArray

_INT16 = 32767
_JAM = b"\xff" * 10  # Robotiq sends 50; ten in a row cannot be a request


def wrench_counts(wrench_sensor: FloatArray) -> tuple[int, int, int, int, int, int]:
    """[N, N·m] -> the stream's int16 counts (0.01 N, 0.001 N·m), saturating at the int16 range."""
    scale = np.array([1 / FORCE_N_PER_COUNT] * 3 + [1 / TORQUE_NM_PER_COUNT] * 3)
    counts = np.clip(np.rint(np.asarray(wrench_sensor, dtype=float) * scale), -_INT16, _INT16)
    return tuple(int(c) for c in counts)  # type: ignore[return-value]


class FT300Pty:
    """Owns the pty master; ``port`` is the slave's path (``/dev/pts/N``) for the driver to open."""

    def __init__(self, read_wrench_sensor: Callable[[], FloatArray], rate_hz: float = 100.0) -> None:
        self._read = read_wrench_sensor
        self.period_s = 1.0 / rate_hz
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # the slave stays open here, so the driver closing it does not hang up the line
        self.port = os.ttyname(self._slave)
        os.set_blocking(self.master, False)  # a full line (nobody reading) loses bytes instead of stalling
        self.streaming = False
        self.dead = False
        self.frames_sent = 0
        self._request = write_register_request(REGISTER_STREAM_OUTPUT, STREAM_ON_VALUE)
        self._echo = write_register_echo(REGISTER_STREAM_OUTPUT)
        self._received = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ft300-pty", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def kill(self) -> None:
        """A dead sensor: no more frames, no answer."""
        self.dead, self.streaming = True, False

    def revive(self) -> None:
        """A working sensor again (silent until asked to stream, as after a power cycle)."""
        self.dead = False

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _run(self) -> None:
        next_frame = time.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, next_frame - time.monotonic()) if self.streaming else 0.01
            ready, _, _ = select.select([self.master], [], [], timeout)
            if ready:
                try:
                    self._on_bytes(os.read(self.master, 1024))
                except OSError:
                    return
            if self.streaming and time.monotonic() >= next_frame:
                self._write(encode_frame(wrench_counts(self._read())))
                self.frames_sent += 1
                # Keep the rate: a late frame does not shift the ones after it (up to one period of catch-up).
                next_frame = max(next_frame + self.period_s, time.monotonic() - self.period_s)

    def _on_bytes(self, data: bytes) -> None:
        if self.dead:
            return
        self._received += data
        if _JAM in self._received:
            self.streaming = False
            self._received = self._received.replace(b"\xff", b"")
        if self._request in self._received:
            self._received = self._received.replace(self._request, b"")
            self._write(self._echo)
            self.streaming = True
        del self._received[:-64]  # a request is 11 bytes; keep only a tail to find one split across reads

    def _write(self, data: bytes) -> None:
        # Nobody reads and the pty's buffer is full: the bytes are lost, as on a serial line.
        with contextlib.suppress(OSError):
            os.write(self.master, data)
