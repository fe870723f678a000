"""The ``igtl`` ultrasound source: images from a scanner over OpenIGTLink, as PLUS Server sends them.

Each IMAGE message of the configured device is one frame: grey-scale, 8- or 16-bit, one slice (PLUS sends a frame as
i × j × 1), of the size the probe's spatial calibration was made at (the detection pipeline resamples it through that
calibration onto the detector's grid). The message's own timestamp (seconds since 1970, the scanner's clock) is kept
and mapped onto the robot clock through this host's wall clock at each ``poll``; so the scanner's clock must follow
this host's (NTP, or the same machine), and what remains of a difference is the probe's temporal calibration.

A frame that cannot be used is dropped and counted, never raised into the control tick: another device name, a
colour or floating-point image, a volume, a size the calibration was not made for, a timestamp that does not move
forward, an undecodable body. ``problems`` counts each reason and ``last_problem`` says the latest in words. Before
any frame has been used, ``ready`` raises ``UltrasoundSourceError`` with the reason when the first frames are all
refused, or when no server answers in ``connect_timeout_s``: a clear message before the arm moves. A server that stops
sending is silence (``poll`` returns nothing), which the safety monitor's detector watchdog turns into hold, then stop.

Dropped frames are the refused ones, the ones that overflowed the queue, and the gaps in the scanner's timestamps
longer than 1.5 nominal periods (frames the scanner or the network lost); ``seq`` numbers them all, so its gaps are
the drops.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.errors import ConfigError, UltrasoundSourceError
from controller.interop.igtl import IgtlReceiver, Received
from controller.sensing.calibration import ProbeCalibration
from controller.sensing.ultrasound import SourceClock, SourceStats, UltrasoundImage

STATS_WINDOW = 200  # frames the rate and latency are measured over
REFUSED_BEFORE_ERROR = 5  # refused frames in a row, before any was used, that make ``ready`` raise


@dataclass(frozen=True)
class IgtlSourceConfig:
    """Where the scanner's OpenIGTLink server is and what it sends. PLUS Server's default port is 18944 and its
    image device is named after the image's frame and the reference frame, "Image_Reference"."""

    host: str = "127.0.0.1"
    port: int = 18944
    device_name: str = "Image_Reference"
    frame_rate_hz: float = 10.0  # nominal; gaps in the stamps beyond 1.5 periods count as dropped frames
    connect_timeout_s: float = 10.0
    queue_frames: int = 64  # frames held between two polls before the oldest are dropped

    def __post_init__(self) -> None:
        if not self.host:
            raise ConfigError("igtl source host is empty; give the scanner's (or PLUS Server's) address")
        if not (1 <= self.port <= 65535):
            raise ConfigError(f"igtl source port={self.port} is not allowed; allowed: 1–65535 (PLUS: 18944)")
        if not (0 < len(self.device_name.encode()) <= 20):
            raise ConfigError(f"igtl source device_name={self.device_name!r}: OpenIGTLink device names are 1–20 bytes")
        if not (math.isfinite(self.frame_rate_hz) and 0.5 <= self.frame_rate_hz <= 200.0):
            raise ConfigError(f"igtl source frame_rate_hz={self.frame_rate_hz} is outside 0.5–200 Hz")
        if not (0.1 <= self.connect_timeout_s <= 600.0):
            raise ConfigError(f"igtl source connect_timeout_s={self.connect_timeout_s} is outside 0.1–600 s")
        if not (1 <= self.queue_frames <= 10_000):
            raise ConfigError(f"igtl source queue_frames={self.queue_frames} is outside 1–10000")


class _Refused(Exception):
    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


@dataclass(frozen=True)
class _Accepted:
    seq: int
    stamp_wall_s: float
    received_wall_s: float
    pixels: npt.NDArray[np.uint8] | npt.NDArray[np.uint16]


class IgtlUltrasoundSource:
    """``UltrasoundSource`` over OpenIGTLink (``clock = "wall"``: never waited for)."""

    clock: SourceClock = "wall"

    def __init__(self, config: IgtlSourceConfig, calibration: ProbeCalibration) -> None:
        self.config = config
        self.calibration = calibration
        self.name = f"igtl://{config.host}:{config.port}/{config.device_name}"
        self.frame_rate_hz = config.frame_rate_hz
        self._period_s = 1.0 / config.frame_rate_hz
        self._receiver = IgtlReceiver(config.host, config.port, queue_size=config.queue_frames)
        self._started_at: float | None = None
        self._pending: deque[_Accepted] = deque()
        self._seq = 0
        self._last_stamp_s = -math.inf  # the last used frame's stamp: stamps must increase
        self._slot_stamp_s = -math.inf  # the last stamp that took a seq slot (used or refused), for gaps
        self._used = 0
        self._refused_in_a_row = 0
        self._overflow_seen = 0
        self.problems: Counter[str] = Counter()
        self.last_problem: str | None = None
        self._received_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self._latency_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self._frames = 0

    # --- UltrasoundSource ----------------------------------------------------------------------------------

    def start(self) -> None:
        if self._started_at is None:
            self._started_at = time.monotonic()
            self._receiver.start()

    def ready(self) -> bool:
        if self._started_at is None:
            raise UltrasoundSourceError(f"{self.name}: ready() before start()")
        self._pump()
        if self._used > 0 or self._pending:
            return True
        if self._refused_in_a_row >= REFUSED_BEFORE_ERROR and self.last_problem is not None:
            raise UltrasoundSourceError(
                f"{self.name}: the first {self._refused_in_a_row} frames were refused: {self.last_problem}"
            )
        if self._receiver.protocol_error is not None:
            raise UltrasoundSourceError(f"{self.name}: {self._receiver.protocol_error}")
        waited_s = time.monotonic() - self._started_at
        if self._receiver.connections == 0 and waited_s > self.config.connect_timeout_s:
            raise UltrasoundSourceError(
                f"{self.name}: no OpenIGTLink server answered in {self.config.connect_timeout_s:g} s "
                f"({self._receiver.last_error}); is PLUS Server (or the scanner's streamer) running on that port?"
            )
        return False

    def poll(self, now_s: float) -> list[UltrasoundImage]:
        """The frames received since the last poll, their stamps mapped onto the robot clock (``now_s`` is the
        robot clock at this moment, read against this host's wall clock)."""
        self._pump()
        offset_s = now_s - time.time()  # robot clock − wall clock, now
        images = []
        while self._pending:
            frame = self._pending.popleft()
            received_s = frame.received_wall_s + offset_s
            images.append(
                UltrasoundImage(
                    seq=frame.seq,
                    time_s=frame.stamp_wall_s + offset_s,
                    received_s=received_s,
                    pixels=frame.pixels,
                )
            )
            self._received_s.append(received_s)
            self._used += 1
        return images

    def stats(self) -> SourceStats:
        received = list(self._received_s)
        span_s = received[-1] - received[0] if len(received) > 1 else 0.0
        rate = (len(received) - 1) / span_s if span_s > 0 else 0.0
        latency = float(np.median(self._latency_s)) * 1e3 if self._latency_s else math.nan
        return SourceStats(frames=self._frames, dropped=self.dropped, rate_hz=rate, latency_ms_median=latency)

    def close(self) -> None:
        self._receiver.close()

    # --- what else a console shows ---------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self._receiver.connected

    @property
    def dropped(self) -> int:
        return sum(self.problems.values())

    # --- internals -------------------------------------------------------------------------------------------

    def _pump(self) -> None:
        for item in self._receiver.drain():
            if item.message_type != "IMAGE":
                continue  # PLUS sends its transforms and status alongside; they are not this source's business
            try:
                pixels = self._pixels(item)
                self._check_time(item.timestamp_s)
            except _Refused as refused:
                self._refuse(refused, item.timestamp_s)
                continue
            self._accept(item, pixels)
        overflow = self._receiver.overflowed - self._overflow_seen
        if overflow:
            self._overflow_seen += overflow
            self._seq += overflow
            self.problems["overflow"] += overflow
            self.last_problem = f"{overflow} frames arrived faster than they were polled and were dropped"

    def _pixels(self, item: Received) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16]:
        want = self.config.device_name
        if item.device_name != want:
            raise _Refused(
                "device", f"an IMAGE from device {item.device_name!r}; this source takes {want!r} (device_name)"
            )
        if item.message is None:
            raise _Refused("undecodable", f"an IMAGE that could not be decoded: {item.error}")
        image = np.asarray(item.message.image)
        if image.ndim == 4:
            raise _Refused(
                "components",
                f"an IMAGE with {image.shape[3]} components per pixel (colour); allowed: 1 (grey-scale B-mode)",
            )
        if image.dtype.kind != "u" or image.dtype.itemsize not in (1, 2):
            raise _Refused("type", f"an IMAGE of pixel type {image.dtype.name}; allowed: uint8, uint16")
        if image.ndim != 3 or image.shape[0] != 1:
            raise _Refused(
                "volume",
                f"an IMAGE of size i×j×k = {'×'.join(str(n) for n in image.shape[::-1])}; allowed: one slice "
                "(k = 1), as PLUS sends a frame (send a 2-D array from pyigtl as shape (1, rows, columns))",
            )
        rows, cols = image.shape[1:]
        c = self.calibration
        if (rows, cols) != (c.height_px, c.width_px):
            raise _Refused(
                "size",
                f"an IMAGE of {cols}×{rows} px; the probe calibration (version {c.version}) is for "
                f"{c.width_px}×{c.height_px} px: calibrate this probe at this image size",
            )
        native = image[0].astype(image.dtype.newbyteorder("="), copy=True)  # owned, writable, native order
        return native

    def _check_time(self, stamp_s: float) -> None:
        if not math.isfinite(stamp_s) or stamp_s <= 0.0:
            raise _Refused("timestamp", f"an IMAGE stamped {stamp_s}; OpenIGTLink stamps are seconds since 1970")
        if stamp_s <= self._last_stamp_s:
            raise _Refused(
                "timestamp",
                f"an IMAGE stamped {stamp_s:.6f} s, not after the previous frame's {self._last_stamp_s:.6f} s "
                "(timestamps must increase: is the scanner's clock being reset?)",
            )

    def _refuse(self, refused: _Refused, stamp_s: float) -> None:
        self._seq += 1
        if math.isfinite(stamp_s) and stamp_s > self._slot_stamp_s:
            self._slot_stamp_s = stamp_s  # the refused frame took its slot: not a gap too
        self.problems[refused.reason] += 1
        self.last_problem = str(refused)
        if self._used == 0 and not self._pending:
            self._refused_in_a_row += 1

    def _accept(self, item: Received, pixels: npt.NDArray[np.uint8] | npt.NDArray[np.uint16]) -> None:
        gap_s = item.timestamp_s - self._slot_stamp_s
        if math.isfinite(gap_s) and gap_s > 1.5 * self._period_s:
            missed = round(gap_s / self._period_s) - 1
            self._seq += missed
            self.problems["gap"] += missed
        self._last_stamp_s = self._slot_stamp_s = item.timestamp_s
        self._refused_in_a_row = 0
        self._frames += 1
        self._latency_s.append(item.received_wall_s - item.timestamp_s)
        if len(self._pending) >= self.config.queue_frames:
            self._pending.popleft()
            self.problems["overflow"] += 1
        self._pending.append(_Accepted(self._seq, item.timestamp_s, item.received_wall_s, pixels))
        self._seq += 1
