"""The ``video`` ultrasound source: a scanner's video output through a frame grabber (OpenCV's ``VideoCapture``).

Many scanners have no streaming interface but a video output (HDMI, DVI, S-video); a USB frame grabber turns it
into a camera device. What arrives is the scanner's whole screen: the B-mode image sits in one rectangle of it
(``crop``, in screen pixels), surrounded by menus and labels. Each captured frame is converted to grey, cropped to
that rectangle and stamped **at capture** with this host's clock (a grabber carries no acquisition time; the delay
between the scanner forming the image and the grab is what the probe's temporal calibration measures as its lag).

``device`` is a device index (``0`` for ``/dev/video0``), a URL, or a video file; a file is read at
``frame_rate_hz`` as if it were live (for demos and tests) and ends in silence. Capture runs on a thread of its own
so ``poll`` never blocks; frames beyond ``queue_frames`` between two polls are dropped (oldest first) and counted.
A grabber that cannot be opened, a crop outside the screen or a cropped size the probe's calibration was not made
for: ``ready`` raises ``UltrasoundSourceError`` saying what to change, before the arm moves. A grabber that stops
delivering is silence, which the safety monitor's detector watchdog turns into hold, then stop.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.errors import ConfigError, UltrasoundSourceError
from controller.sensing.calibration import ProbeCalibration
from controller.sensing.ultrasound import SourceClock, SourceStats, UltrasoundImage, stats_from

STATS_WINDOW = 200  # frames the rate and latency are measured over


@dataclass(frozen=True)
class VideoSourceConfig:
    """The grabber and where the B-mode image is on the scanner's screen (``crop`` = x, y, width, height [px])."""

    device: int | str = 0
    crop: tuple[int, int, int, int] | None = None  # None: the whole frame is the image
    frame_rate_hz: float = 30.0  # nominal; also the pace a video file is read at
    open_timeout_s: float = 5.0
    queue_frames: int = 64

    def __post_init__(self) -> None:
        if isinstance(self.device, int) and not 0 <= self.device <= 63:
            raise ConfigError(f"video source device={self.device}; allowed: a device index 0–63, a URL or a file")
        if isinstance(self.device, str) and not self.device:
            raise ConfigError("video source device is empty; give a device index, a URL or a video file")
        if self.crop is not None:
            x, y, w, h = self.crop
            if x < 0 or y < 0 or w < 16 or h < 16:
                raise ConfigError(
                    f"video source crop={self.crop}: x, y ≥ 0 and width, height ≥ 16 px (the image's rectangle "
                    "on the scanner's screen)"
                )
        if not (math.isfinite(self.frame_rate_hz) and 0.5 <= self.frame_rate_hz <= 240.0):
            raise ConfigError(f"video source frame_rate_hz={self.frame_rate_hz} is outside 0.5–240 Hz")
        if not 0.1 <= self.open_timeout_s <= 120.0:
            raise ConfigError(f"video source open_timeout_s={self.open_timeout_s} is outside 0.1–120 s")
        if not 1 <= self.queue_frames <= 10_000:
            raise ConfigError(f"video source queue_frames={self.queue_frames} is outside 1–10000")


@dataclass(frozen=True)
class _Grabbed:
    seq: int
    wall_s: float
    pixels: npt.NDArray[np.uint8]


def _open_capture(device: int | str) -> Any:
    import cv2  # optional extra: pip install '.[video]'

    return cv2.VideoCapture(device)


def _to_grey(frame: np.ndarray) -> npt.NDArray[np.uint8]:
    import cv2

    if frame.ndim == 2:
        return np.ascontiguousarray(frame, dtype=np.uint8)
    return np.ascontiguousarray(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))


class VideoUltrasoundSource:
    """``UltrasoundSource`` through a frame grabber (``clock = "wall"``: never waited for)."""

    clock: SourceClock = "wall"

    def __init__(self, config: VideoSourceConfig, calibration: ProbeCalibration) -> None:
        self.config = config
        self.calibration = calibration
        self.name = f"video://{config.device}"
        self.frame_rate_hz = config.frame_rate_hz
        self._is_file = isinstance(config.device, str) and Path(config.device).is_file()
        self._lock = threading.Lock()
        self._queue: deque[_Grabbed] = deque()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._problem: str | None = None  # why capture cannot go on (set by the thread)
        self._seq = 0
        self._dropped = 0
        self._started_at: float | None = None
        self._received_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self._latency_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self._seqs: deque[int] = deque(maxlen=STATS_WINDOW)
        self._frames = 0

    # --- UltrasoundSource ----------------------------------------------------------------------------------

    def start(self) -> None:
        if self._thread is None:
            self._started_at = time.monotonic()
            self._thread = threading.Thread(target=self._capture, name="video-source", daemon=True)
            self._thread.start()

    def ready(self) -> bool:
        if self._started_at is None:
            raise UltrasoundSourceError(f"{self.name}: ready() before start()")
        with self._lock:
            if self._queue or self._frames:
                return True
            problem = self._problem
        if problem is not None:
            raise UltrasoundSourceError(f"{self.name}: {problem}")
        if time.monotonic() - self._started_at > self.config.open_timeout_s:
            raise UltrasoundSourceError(
                f"{self.name}: no frame in {self.config.open_timeout_s:g} s; is the grabber connected and the "
                "scanner's video output on?"
            )
        return False

    def poll(self, now_s: float) -> list[UltrasoundImage]:
        """The frames grabbed since the last poll, their capture stamps mapped onto the robot clock (``now_s``)."""
        offset_s = now_s - time.time()  # robot clock − wall clock, now
        with self._lock:
            grabbed, self._queue = list(self._queue), deque()
        images = []
        for frame in grabbed:
            stamp_s = frame.wall_s + offset_s
            images.append(UltrasoundImage(seq=frame.seq, time_s=stamp_s, received_s=now_s, pixels=frame.pixels))
            self._received_s.append(now_s)
            self._latency_s.append(now_s - stamp_s)
            self._seqs.append(frame.seq)
            self._frames += 1
        return images

    def stats(self) -> SourceStats:
        got = stats_from(list(self._received_s), list(self._latency_s), list(self._seqs))
        return SourceStats(
            frames=self._frames, dropped=self._dropped, rate_hz=got.rate_hz, latency_ms_median=got.latency_ms_median
        )

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    @property
    def last_problem(self) -> str | None:
        return self._problem

    # --- the capture thread ----------------------------------------------------------------------------------

    def _capture(self) -> None:
        try:
            capture = _open_capture(self.config.device)
        except ImportError:
            self._problem = "the video source needs OpenCV: pip install '.[video]'"
            return
        if not capture.isOpened():
            self._problem = (
                f"the grabber {self.config.device!r} could not be opened (no such device, file or URL, or it is in "
                "use by another program)"
            )
            return
        period_s = 1.0 / self.config.frame_rate_hz
        next_s = time.monotonic()
        try:
            while not self._stop.is_set():
                if self._is_file:  # a file plays at the nominal rate, as a live grabber delivers
                    delay = next_s - time.monotonic()
                    if delay > 0:
                        self._stop.wait(delay)
                    next_s += period_s
                ok, frame = capture.read()
                wall_s = time.time()  # stamped at capture: a grabber carries no acquisition time
                if not ok:
                    if self._is_file:
                        return  # the end of a file is silence
                    self._stop.wait(period_s)
                    continue
                try:
                    pixels = self._crop(_to_grey(frame))
                except UltrasoundSourceError as e:
                    self._problem = str(e).removeprefix(f"{self.name}: ")
                    return
                with self._lock:
                    self._queue.append(_Grabbed(self._seq, wall_s, pixels))
                    self._seq += 1
                    while len(self._queue) > self.config.queue_frames:
                        self._queue.popleft()
                        self._dropped += 1
        finally:
            capture.release()

    def _crop(self, grey: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        rows, cols = grey.shape
        if self.config.crop is not None:
            x, y, w, h = self.config.crop
            if x + w > cols or y + h > rows:
                raise UltrasoundSourceError(
                    f"{self.name}: crop={self.config.crop} reaches outside the grabbed {cols}×{rows} px screen; "
                    "set the image's rectangle within it"
                )
            grey = grey[y : y + h, x : x + w]
        c = self.calibration
        if grey.shape != (c.height_px, c.width_px):
            raise UltrasoundSourceError(
                f"{self.name}: the cropped image is {grey.shape[1]}×{grey.shape[0]} px; the probe calibration "
                f"(version {c.version}) is for {c.width_px}×{c.height_px} px: set crop to the image's rectangle or "
                "calibrate this probe at this size"
            )
        return np.ascontiguousarray(grey)
