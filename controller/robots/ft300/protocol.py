"""The Robotiq FT300's serial protocols: Modbus RTU to configure it, and its binary stream of wrench frames.

Stream frame, 16 bytes, sent at ~100 Hz once register 410 holds 0x0200:

    0x20 0x4E | Fx Fy Fz Mx My Mz (int16 little-endian each) | CRC-16/Modbus of the first 14 bytes (LE)

Forces are counts of 0.01 N, torques counts of 0.001 N·m, in the sensor's own frame. Writing a burst of 0xFF
bytes (50 in Robotiq's driver) stops the stream and returns the sensor to Modbus. The serial line is 19200 baud,
8N1, slave address 9. Sources: Robotiq FT sensor manual (stream output section) and Robotiq's ROS driver
(rq_sensor_com.c: 0x20 0x4E header, CRC over 14 bytes, register 410 = 0x0200, 50-byte 0xFF jam).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

HEADER = b"\x20\x4e"
FRAME_LEN = 16
FORCE_N_PER_COUNT = 0.01
TORQUE_NM_PER_COUNT = 0.001
REGISTER_STREAM_OUTPUT = 410
STREAM_ON_VALUE = 0x0200
DEFAULT_SLAVE = 9
JAM_SIGNAL = b"\xff" * 50
_FRAME = struct.Struct("<2s6hH")
_COUNTS = struct.Struct("<6h")


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_TABLE = _crc_table()


def crc16_modbus(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/Modbus (poly 0xA001 reflected, init 0xFFFF); transmitted low byte first."""
    crc = 0xFFFF
    for b in data:
        crc = (crc >> 8) ^ _TABLE[(crc ^ b) & 0xFF]
    return crc


@dataclass(frozen=True, slots=True)
class RawFrame:
    """One stream frame as counts: (Fx, Fy, Fz, Mx, My, Mz)."""

    counts: tuple[int, int, int, int, int, int]

    def wrench(self) -> tuple[float, float, float, float, float, float]:
        """[N, N·m] in the sensor frame."""
        c = self.counts
        f, t = FORCE_N_PER_COUNT, TORQUE_NM_PER_COUNT
        return (c[0] * f, c[1] * f, c[2] * f, c[3] * t, c[4] * t, c[5] * t)


def encode_frame(counts: tuple[int, int, int, int, int, int]) -> bytes:
    """A stream frame for these counts (what the sensor sends); used by drivers' self-tests and peers."""
    body = HEADER + _COUNTS.pack(*counts)
    return body + struct.pack("<H", crc16_modbus(body))


class FrameParser:
    """Turns a byte stream into frames: syncs on the header, checks the CRC, resyncs after a bad frame.

    A frame with a bad CRC is dropped and the search for a header restarts one byte after its start, so a
    corrupted or truncated frame costs that frame only.
    """

    __slots__ = ("_buf", "bytes_skipped", "crc_errors", "frames")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.crc_errors = 0
        self.bytes_skipped = 0

    def feed(self, data: bytes) -> list[RawFrame]:
        buf = self._buf
        buf += data
        out: list[RawFrame] = []
        while True:
            i = buf.find(HEADER)
            if i < 0:
                keep = 1 if buf[-1:] == HEADER[:1] else 0  # a header may be split across reads
                self.bytes_skipped += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if i:
                self.bytes_skipped += i
                del buf[:i]
            if len(buf) < FRAME_LEN:
                return out
            _, fx, fy, fz, mx, my, mz, crc = _FRAME.unpack_from(buf)
            if crc16_modbus(memoryview(buf)[:14]) == crc:
                out.append(RawFrame((fx, fy, fz, mx, my, mz)))
                self.frames += 1
                del buf[:FRAME_LEN]
            else:
                self.crc_errors += 1
                self.bytes_skipped += 1
                del buf[:1]


def write_register_request(register: int, value: int, slave: int = DEFAULT_SLAVE) -> bytes:
    """Modbus RTU function 16 (write multiple registers) of one register, as Robotiq's driver sends it."""
    body = struct.pack(">BBHHBH", slave, 0x10, register, 1, 2, value)
    return body + struct.pack("<H", crc16_modbus(body))


def write_register_echo(register: int, slave: int = DEFAULT_SLAVE) -> bytes:
    """The sensor's reply to ``write_register_request``: address, function, register, count, CRC."""
    body = struct.pack(">BBHH", slave, 0x10, register, 1)
    return body + struct.pack("<H", crc16_modbus(body))
