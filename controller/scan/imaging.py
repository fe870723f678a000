"""Ultrasound frames and spinous-process detections for the scan, off the control loop's path.

The scan asks for a frame every 1/frame_rate s of its clock (``submit``) and uses the detection one frame period
later (``result``). ``ProcessImaging`` renders and detects in a separate process (the second core), so a tick
never computes an image. In simulation the loop's clock is simulated: if a result is late in wall-clock time the
job waits for it, which costs wall time but never shifts a tick in simulated time, so a scan is reproducible
whatever the machine's load. ``InlineImaging`` does the same work synchronously (tests, one-core runs).

Frames are kept at the detector's input resolution, 160 × 120 at 0.5 mm per pixel (the 640 × 480 frame averaged
over 4 × 4 blocks): the reconstruction's default voxel is 0.5 mm, and a full scan then stores ~30 MB, not 0.5 GB.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from controller.errors import ControllerError
from controller.robots.base import FloatArray

STORED_SHAPE = (120, 160)  # rows, columns of a stored frame
STORED_PIXEL_MM = 0.5


class ImagingError(ControllerError):
    """The imaging process failed or did not answer in time."""


@dataclass(frozen=True)
class FrameRequest:
    seq: int
    time_s: float
    T_patient_probe: FloatArray  # (4, 4) [m]
    force_n: float


@dataclass(frozen=True)
class FrameResult:
    seq: int
    time_s: float
    image: npt.NDArray[np.uint8]  # STORED_SHAPE, row 0 at the probe face, column 0 at probe −x
    present: bool
    confidence: float
    x_px: float  # in the 640 × 480 frame
    y_px: float
    lateral_offset_mm: float  # + towards probe +x, 0 = image centre line
    truth_lateral_mm: float | None  # the simulator's ground truth (evaluation only; never fed to the controller)
    truth_level: str | None
    render_ms: float
    detect_ms: float


class Imager:
    """The simulated probe and the detector for one phantom (lives in whichever process does the imaging)."""

    def __init__(self, phantom_dir: Path, render_scale: float, torch_threads: int = 1) -> None:
        from models.detector import SpinousProcessDetector
        from models.phantom import load_phantom
        from models.ultrasound import UltrasoundConfig, UltrasoundSimulator

        self.phantom = load_phantom(Path(phantom_dir))
        self.simulator = UltrasoundSimulator(self.phantom, UltrasoundConfig(render_scale=render_scale))
        self.detector = SpinousProcessDetector.load_default(num_threads=torch_threads)

    def process(self, request: FrameRequest) -> FrameResult:
        t0 = time.perf_counter()
        frame = self.simulator.render(request.T_patient_probe, request.force_n)
        t1 = time.perf_counter()
        detection = self.detector.detect(frame.image)
        t2 = time.perf_counter()
        h, w = STORED_SHAPE
        small = frame.image.reshape(h, frame.image.shape[0] // h, w, frame.image.shape[1] // w).mean(axis=(1, 3))
        truth = frame.spinous if frame.sp_in_view else None
        return FrameResult(
            seq=request.seq,
            time_s=request.time_s,
            image=np.round(small).astype(np.uint8),
            present=bool(detection.present),
            confidence=float(detection.confidence),
            x_px=float(detection.x_px),
            y_px=float(detection.y_px),
            lateral_offset_mm=float(detection.lateral_offset_mm),
            truth_lateral_mm=None if truth is None else float(truth.lateral_mm),
            truth_level=None if truth is None else truth.level,
            render_ms=(t1 - t0) * 1e3,
            detect_ms=(t2 - t1) * 1e3,
        )


class ImagingPipeline(Protocol):
    def start(self) -> None:
        """Begin starting up; returns at once (``ready`` says when frames can be asked for)."""

    def ready(self) -> bool:
        """Whether the pipeline has started; raises ``ImagingError`` if it cannot."""

    def submit(self, request: FrameRequest) -> None: ...

    def result(self, seq: int, timeout_s: float = 30.0) -> FrameResult: ...

    def close(self) -> None: ...


class InlineImaging:
    def __init__(self, phantom_dir: Path, render_scale: float) -> None:
        self._args = (phantom_dir, render_scale)
        self._results: dict[int, FrameResult] = {}
        self._imager: Imager | None = None

    def start(self) -> None:
        self._imager = Imager(*self._args)

    def ready(self) -> bool:
        return self._imager is not None

    def submit(self, request: FrameRequest) -> None:
        if self._imager is None:
            raise ImagingError("imaging not started")
        self._results[request.seq] = self._imager.process(request)

    def result(self, seq: int, timeout_s: float = 30.0) -> FrameResult:
        return self._results.pop(seq)

    def close(self) -> None:
        self._imager = None


def _imaging_process(phantom_dir: str, render_scale: float, requests: Any, results: Any) -> None:
    try:
        imager = Imager(Path(phantom_dir), render_scale)
        results.put(("ready", None))
    except Exception as error:  # reported to the parent, which refuses to start the scan
        results.put(("error", f"{type(error).__name__}: {error}"))
        return
    while True:
        request = requests.get()
        if request is None:
            return
        try:
            results.put(("frame", imager.process(request)))
        except Exception as error:
            results.put(("error", f"{type(error).__name__}: {error}"))


class ProcessImaging:
    """Rendering and detection in a child process (spawned, so it shares no PyBullet or torch state)."""

    def __init__(self, phantom_dir: Path, render_scale: float, startup_timeout_s: float = 120.0) -> None:
        self._args = (str(phantom_dir), render_scale)
        self._startup_timeout_s = startup_timeout_s
        self._context = mp.get_context("spawn")
        self._process: Any = None
        self._pending: dict[int, FrameResult] = {}

    def start(self) -> None:
        self._requests = self._context.Queue()
        self._results = self._context.Queue()
        self._process = self._context.Process(
            target=_imaging_process, args=(*self._args, self._requests, self._results), daemon=True
        )
        self._process.start()
        self._started_at = time.monotonic()
        self._ready = False

    def ready(self) -> bool:
        """Non-blocking: the child loads torch, the phantom and the detector (seconds), while the arm waits at home.

        The timeout is wall-clock time: it is about a process starting, not about the simulated scan."""
        if self._ready:
            return True
        try:
            kind, payload = self._results.get_nowait()
        except queue.Empty:
            if self._process is None or not self._process.is_alive():
                raise ImagingError("the imaging process exited while starting") from None
            if time.monotonic() - self._started_at > self._startup_timeout_s:
                self.close()
                raise ImagingError(
                    f"the imaging process did not start within {self._startup_timeout_s:.0f} s"
                ) from None
            return False
        if kind != "ready":
            self.close()
            raise ImagingError(f"the imaging process did not start: {payload}")
        self._ready = True
        return True

    def submit(self, request: FrameRequest) -> None:
        self._requests.put(request)

    def result(self, seq: int, timeout_s: float = 30.0) -> FrameResult:
        deadline = time.monotonic() + timeout_s
        while seq not in self._pending:
            kind, payload = self._get(max(0.0, deadline - time.monotonic()))
            if kind == "error":
                raise ImagingError(f"imaging failed: {payload}")
            self._pending[payload.seq] = payload
        return self._pending.pop(seq)

    def _get(self, timeout_s: float) -> tuple[str, Any]:
        """The next message, polling so that a dead child is noticed at once rather than after the timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                item: tuple[str, Any] = self._results.get(timeout=min(0.5, max(0.0, deadline - time.monotonic())))
                return item
            except queue.Empty:
                if self._process is None or not self._process.is_alive():
                    code = None if self._process is None else self._process.exitcode
                    raise ImagingError(f"the imaging process has exited (code {code})") from None
                if time.monotonic() >= deadline:
                    raise ImagingError(f"no answer from the imaging process within {timeout_s:.0f} s") from None

    def close(self) -> None:
        if self._process is None:
            return
        try:
            self._requests.put(None)
            self._process.join(timeout=5)
        finally:
            if self._process.is_alive():
                self._process.kill()
            self._process = None


def make_imaging(kind: str, phantom_dir: Path, render_scale: float) -> ImagingPipeline:
    if kind == "process":
        return ProcessImaging(phantom_dir, render_scale)
    return InlineImaging(phantom_dir, render_scale)
