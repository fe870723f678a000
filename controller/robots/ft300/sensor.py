"""Robotiq FT300 over its serial stream: start, poll without blocking, zero, and judge the stream's health.

``poll()`` is meant to be called every control tick: it reads whatever bytes have arrived (never waits), parses
them and returns the newest sample. Each good frame increments ``seq``, which is what the safety layer watches
for a stale sensor (``Observation.wrench_seq``).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

from controller.errors import ConfigError, FT300Error
from controller.robots.ft300.protocol import (
    DEFAULT_SLAVE,
    JAM_SIGNAL,
    REGISTER_STREAM_OUTPUT,
    STREAM_ON_VALUE,
    FrameParser,
    write_register_echo,
    write_register_request,
)

Wrench6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class FT300Config:
    port: str = "/dev/ttyUSB0"
    baudrate: int = 19200
    slave_address: int = DEFAULT_SLAVE
    expected_rate_hz: float = 100.0
    rate_tolerance: float = 0.2  # the measured rate may differ from the expected one by this fraction
    rate_window_s: float = 1.0
    stale_after_s: float = 0.05  # five missed frames
    range_force_n: float = 300.0  # the FT300's rated range; a reading at or beyond it is saturated
    range_torque_nm: float = 30.0
    zero_samples: int = 20
    start_timeout_s: float = 2.0
    jam_settle_s: float = 0.1  # Robotiq's driver waits 100 ms for the sensor to leave stream mode

    def __post_init__(self) -> None:
        for name in ("expected_rate_hz", "rate_window_s", "stale_after_s", "range_force_n", "range_torque_nm"):
            value = getattr(self, name)
            if not value > 0:
                raise ConfigError(f"FT300Config.{name}={value!r} must be > 0")
        if not 0 < self.rate_tolerance < 1:
            raise ConfigError(f"FT300Config.rate_tolerance={self.rate_tolerance} must be in (0, 1)")
        if self.zero_samples < 1:
            raise ConfigError(f"FT300Config.zero_samples={self.zero_samples} must be >= 1")


class SerialPort(Protocol):
    """The part of ``serial.Serial`` the driver uses."""

    @property
    def in_waiting(self) -> int: ...
    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes, /) -> int | None: ...
    def reset_input_buffer(self) -> None: ...
    def close(self) -> None: ...


def open_serial(config: FT300Config) -> SerialPort:
    import serial  # pyserial

    try:
        port: SerialPort = serial.Serial(
            config.port, baudrate=config.baudrate, bytesize=8, parity="N", stopbits=1, timeout=0
        )
    except serial.SerialException as exc:
        raise FT300Error(f"cannot open the FT300 serial port {config.port!r}: {exc}") from exc
    return port


@dataclass(frozen=True, slots=True)
class WrenchSample:
    """One F/T sample, bias removed: (6,) [N, N·m] in the sensor frame."""

    wrench_sensor: Wrench6
    seq: int
    time_s: float  # when it was read, on the driver's clock
    saturated: bool  # a raw axis reached the sensor's range; the value is a lower bound


@dataclass(frozen=True)
class StreamHealth:
    rate_hz: float  # frames per second over the last ``rate_window_s``
    rate_ok: bool
    stale: bool  # no good frame for longer than ``stale_after_s``
    age_s: float  # since the last good frame (inf before the first)
    frames: int
    crc_errors: int
    bytes_skipped: int

    @property
    def healthy(self) -> bool:
        return self.rate_ok and not self.stale


class FT300Sensor:
    """Driver of one FT300 on a serial port (USB or RS-485)."""

    def __init__(
        self,
        config: FT300Config,
        *,
        port: SerialPort | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.config = config
        self._port = port
        self._clock, self._sleep = clock, sleep
        self._parser = FrameParser()
        self._bias: Wrench6 = (0.0,) * 6
        self._recent_raw: deque[Wrench6] = deque(maxlen=config.zero_samples)
        self._arrivals: deque[float] = deque()
        self._latest: WrenchSample | None = None
        self._seq = 0
        self._last_frame_s = -float("inf")
        self._streaming = False

    # ----- lifecycle -----

    def start(self) -> None:
        """Stop any stream left running, ask for the stream (register 410 = 0x0200), wait for the first frame."""
        if self._port is None:
            self._port = open_serial(self.config)
        port = self._port
        port.write(JAM_SIGNAL)
        self._sleep(self.config.jam_settle_s)
        port.reset_input_buffer()
        port.write(write_register_request(REGISTER_STREAM_OUTPUT, STREAM_ON_VALUE, self.config.slave_address))
        echo = write_register_echo(REGISTER_STREAM_OUTPUT, self.config.slave_address)
        received = bytearray()
        deadline = self._clock() + self.config.start_timeout_s
        while self._clock() < deadline:
            data = self._read_available()
            received += data
            if self._ingest(data):
                self._streaming = True
                return
            self._sleep(0.002)
        got = "its echo but no stream" if echo in received else f"{len(received)} bytes and no valid frame"
        raise FT300Error(
            f"FT300 on {self.config.port!r} did not start streaming within {self.config.start_timeout_s} s: got {got}"
        )

    def stop(self) -> None:
        """Stop the stream and close the port; safe to call twice."""
        if self._port is None:
            return
        try:
            if self._streaming:
                self._port.write(JAM_SIGNAL)
        finally:
            self._port.close()
            self._port = None
            self._streaming = False

    # ----- per tick -----

    def poll(self) -> WrenchSample | None:
        """Read what has arrived (never blocks); return the newest sample, or None before the first."""
        if self._port is None:
            raise FT300Error("FT300Sensor.poll() before start()")
        self._ingest(self._read_available())
        return self._latest

    def zero(self) -> Wrench6:
        """Take the mean of the last ``zero_samples`` raw samples as the bias; call with the probe in free air."""
        now = self._clock()
        if len(self._recent_raw) < self.config.zero_samples or now - self._last_frame_s > self.config.stale_after_s:
            raise FT300Error(
                f"zeroing needs {self.config.zero_samples} fresh samples; have {len(self._recent_raw)}, "
                f"last {now - self._last_frame_s:.3f} s ago (stale after {self.config.stale_after_s} s)"
            )
        n = len(self._recent_raw)
        self._bias = tuple(sum(s[i] for s in self._recent_raw) / n for i in range(6))  # type: ignore[assignment]
        if self._latest is not None:  # the newest sample, until the next arrives, is read with the new bias too
            raw = self._recent_raw[-1]
            self._latest = replace(self._latest, wrench_sensor=tuple(raw[i] - self._bias[i] for i in range(6)))  # type: ignore[arg-type]
        return self._bias

    @property
    def bias(self) -> Wrench6:
        return self._bias

    def health(self) -> StreamHealth:
        now = self._clock()
        cfg = self.config
        self._drop_old_arrivals(now)
        rate = len(self._arrivals) / cfg.rate_window_s
        age = now - self._last_frame_s
        return StreamHealth(
            rate_hz=rate,
            rate_ok=abs(rate - cfg.expected_rate_hz) <= cfg.rate_tolerance * cfg.expected_rate_hz,
            stale=age > cfg.stale_after_s,
            age_s=age,
            frames=self._parser.frames,
            crc_errors=self._parser.crc_errors,
            bytes_skipped=self._parser.bytes_skipped,
        )

    # ----- internals -----

    def _read_available(self) -> bytes:
        assert self._port is not None
        try:
            n = self._port.in_waiting
            return self._port.read(n) if n else b""
        except OSError as exc:  # serial.SerialException derives from OSError
            raise FT300Error(f"FT300 serial port {self.config.port!r} failed: {exc}") from exc

    def _ingest(self, data: bytes) -> bool:
        if not data:
            return False
        frames = self._parser.feed(data)
        if not frames:
            return False
        now = self._clock()
        cfg = self.config
        bias = self._bias
        for frame in frames:
            raw = frame.wrench()
            self._recent_raw.append(raw)
            self._arrivals.append(now)
            self._seq += 1
            saturated = (
                max(abs(raw[0]), abs(raw[1]), abs(raw[2])) >= cfg.range_force_n
                or max(abs(raw[3]), abs(raw[4]), abs(raw[5])) >= cfg.range_torque_nm
            )
            wrench: Wrench6 = (
                raw[0] - bias[0],
                raw[1] - bias[1],
                raw[2] - bias[2],
                raw[3] - bias[3],
                raw[4] - bias[4],
                raw[5] - bias[5],
            )
            self._latest = WrenchSample(wrench, self._seq, now, saturated)
        self._last_frame_s = now
        self._drop_old_arrivals(now)
        return True

    def _drop_old_arrivals(self, now: float) -> None:
        arrivals, horizon = self._arrivals, now - self.config.rate_window_s
        while arrivals and arrivals[0] <= horizon:
            arrivals.popleft()
