"""A pretend FT300 on the far end of a pseudo-terminal: answers the stream request and sends the frames a test asks for.

It encodes frames on its own (struct + a bit-by-bit CRC), not with the driver's encoder, so the driver is tested
against the protocol and not against itself.
"""

from __future__ import annotations

import os
import select
import struct
import threading
import time
import tty


def crc16_modbus_bitwise(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def frame(counts: tuple[int, ...]) -> bytes:
    body = bytes([0x20, 0x4E]) + struct.pack("<6h", *counts)
    return body + struct.pack("<H", crc16_modbus_bitwise(body))


def modbus(body: bytes) -> bytes:
    return body + struct.pack("<H", crc16_modbus_bitwise(body))


# Function 16, slave 9, register 410 (0x019A), one register, two bytes, value 0x0200.
STREAM_REQUEST = modbus(bytes([0x09, 0x10, 0x01, 0x9A, 0x00, 0x01, 0x02, 0x02, 0x00]))
STREAM_ECHO = modbus(bytes([0x09, 0x10, 0x01, 0x9A, 0x00, 0x01]))


class FT300Peer:
    """Owns the pty master. ``port`` is the slave's path for the driver to open with pyserial."""

    def __init__(self, *, answers: bool = True, first_frame: tuple[int, ...] = (0, 0, 0, 0, 0, 0)) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self.answers, self.first_frame = answers, first_frame
        self.received = bytearray()
        self.streaming = False
        self.jams = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def send(self, data: bytes) -> None:
        with self._lock:
            os.write(self.master, data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        os.close(self._slave)

    def _serve(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.01)
            if not ready:
                continue
            try:
                data = os.read(self.master, 1024)
            except OSError:
                return
            self.received += data
            if b"\xff" * 10 in self.received:
                self.jams += 1
                self.streaming = False
                self.received = self.received.replace(b"\xff", b"")
            if self.answers and STREAM_REQUEST in self.received:
                self.received = self.received.replace(STREAM_REQUEST, b"")
                self.streaming = True
                self.send(STREAM_ECHO + frame(self.first_frame))


def wait_until(predicate, timeout_s: float = 2.0) -> None:  # type: ignore[no-untyped-def]
    """Bytes written to a pty master reach the slave asynchronously; wait (bounded) for them."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("the pty peer's bytes did not arrive")
        time.sleep(0.0005)
