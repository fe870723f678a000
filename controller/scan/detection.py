"""Spinous-process detection off the control loop's path: images in, detections out, one frame at a time.

The scan hands every image its ultrasound source delivers to a ``DetectionPipeline`` (``submit``) and applies the
detection when it is due (``result``). ``ProcessDetection`` runs the detector in a child process (the second core),
so a tick never runs a network; ``InlineDetection`` does the same work synchronously (tests, one-core runs). The
pipeline first resamples the source's image through the probe's spatial calibration onto the detector's grid
(640 × 480 at 0.125 mm), so any scanner's image is detected the same way.

Stored frames are kept at the detector's input resolution, 160 × 120 at 0.5 mm per pixel (the 640 × 480 frame
averaged over 4 × 4 blocks): the reconstruction's default voxel is 0.5 mm, and a full scan then stores ~30 MB.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from controller.child_process import ChildProcess
from controller.errors import ControllerError
from controller.sensing.calibration import DETECTOR_PIXEL_MM, ProbeCalibration
from controller.sensing.ultrasound import FrameTruth, UltrasoundImage

STORED_SHAPE = (120, 160)  # rows, columns of a stored frame
STORED_PIXEL_MM = 0.5


def T_probe_stored_image_mm() -> npt.NDArray[np.float64]:
    """(4, 4) stored-frame pixel (col, row, slice, 1) -> probe frame [mm] (PLUS's "ImageToProbe"): pixel centres,
    column 0 at probe −x and the centre line on the probe axis, row 0 half a pixel below the face; the slice axis
    is probe −y, so the map is right-handed (as ``ProbeCalibration.T_probe_image_mm``)."""
    cols = STORED_SHAPE[1]
    T = np.zeros((4, 4))
    T[0, 0], T[0, 3] = STORED_PIXEL_MM, -(cols - 1) / 2.0 * STORED_PIXEL_MM
    T[2, 1], T[2, 3] = STORED_PIXEL_MM, 0.5 * STORED_PIXEL_MM
    T[1, 2] = -1.0
    T[3, 3] = 1.0
    return T


class DetectionError(ControllerError):
    """The detection pipeline failed or did not answer in time."""


@dataclass(frozen=True)
class DetectionResult:
    seq: int
    time_s: float  # the image's own timestamp (robot clock, before the lag correction)
    image: npt.NDArray[np.uint8]  # STORED_SHAPE, row 0 at the probe face, column 0 at probe −x
    present: bool
    confidence: float
    x_px: float  # on the detector's 640 × 480 grid
    y_px: float
    lateral_offset_mm: float  # + towards probe +x, 0 = the probe's axis
    depth_mm: float  # below the probe face, along the probe's +z
    truth: FrameTruth | None  # rides along from a simulated source, for scoring only
    detect_ms: float


class Detector:
    """The detector and the probe's spatial calibration (lives in whichever process does the detection)."""

    def __init__(self, calibration: ProbeCalibration, torch_threads: int = 1) -> None:
        from models.detector import SpinousProcessDetector

        self.resample = calibration.resampler()
        self.detector = SpinousProcessDetector.load_default(num_threads=torch_threads)

    def process(self, image: UltrasoundImage) -> DetectionResult:
        t0 = time.perf_counter()
        frame = self.resample(image.pixels)
        detection = self.detector.detect(frame)
        h, w = STORED_SHAPE
        small = frame.reshape(h, frame.shape[0] // h, w, frame.shape[1] // w).mean(axis=(1, 3))
        return DetectionResult(
            seq=image.seq,
            time_s=image.time_s,
            image=np.round(small).astype(np.uint8),
            present=bool(detection.present),
            confidence=float(detection.confidence),
            x_px=float(detection.x_px),
            y_px=float(detection.y_px),
            lateral_offset_mm=float(detection.lateral_offset_mm),
            depth_mm=(float(detection.y_px) + 0.5) * DETECTOR_PIXEL_MM,
            truth=image.truth,
            detect_ms=(time.perf_counter() - t0) * 1e3,
        )


class DetectionPipeline(Protocol):
    def start(self) -> None:
        """Begin starting up; returns at once (``ready`` says when images can be submitted)."""

    def ready(self) -> bool:
        """Whether the pipeline has started; raises ``DetectionError`` if it cannot."""

    def submit(self, image: UltrasoundImage) -> None: ...

    def result(self, seq: int, timeout_s: float = 30.0) -> DetectionResult:
        """The detection of image ``seq``, waiting up to ``timeout_s`` (wall clock) for it."""

    def poll(self) -> list[DetectionResult]:
        """The detections finished so far, without waiting (for sources on the wall clock)."""

    def close(self) -> None: ...


class InlineDetection:
    def __init__(self, calibration: ProbeCalibration) -> None:
        self.calibration = calibration
        self._results: dict[int, DetectionResult] = {}
        self._detector: Detector | None = None

    def start(self) -> None:
        self._detector = Detector(self.calibration)

    def ready(self) -> bool:
        return self._detector is not None

    def submit(self, image: UltrasoundImage) -> None:
        if self._detector is None:
            raise DetectionError("detection not started")
        self._results[image.seq] = self._detector.process(image)

    def result(self, seq: int, timeout_s: float = 30.0) -> DetectionResult:
        try:
            return self._results.pop(seq)
        except KeyError:
            raise DetectionError(f"image {seq} was never submitted") from None

    def poll(self) -> list[DetectionResult]:
        done = sorted(self._results.values(), key=lambda r: r.seq)
        self._results.clear()
        return done

    def close(self) -> None:
        self._detector = None


def _detection_process(calibration: ProbeCalibration, requests: Any, results: Any) -> None:
    try:
        detector = Detector(calibration)
        results.put(("ready", None))
    except Exception as error:  # reported to the parent, which refuses to start the scan
        results.put(("error", f"{type(error).__name__}: {error}"))
        return
    while True:
        image = requests.get()
        if image is None:
            return
        try:
            results.put(("frame", detector.process(image)))
        except Exception as error:
            results.put(("error", f"{type(error).__name__}: {error}"))


class ProcessDetection:
    """Detection in a child process (spawned, so it shares no PyBullet or torch state)."""

    def __init__(self, calibration: ProbeCalibration, startup_timeout_s: float = 120.0) -> None:
        self._child = ChildProcess(_detection_process, (calibration,), "detection", startup_timeout_s)
        self._pending: dict[int, DetectionResult] = {}

    def start(self) -> None:
        self._child.start()

    def ready(self) -> bool:
        return self._child.ready(DetectionError)

    def submit(self, image: UltrasoundImage) -> None:
        self._child.requests.put(image)

    def result(self, seq: int, timeout_s: float = 30.0) -> DetectionResult:
        deadline = time.monotonic() + timeout_s
        while seq not in self._pending:
            self._take(self._child.get(max(0.0, deadline - time.monotonic()), DetectionError))
        return self._pending.pop(seq)

    def poll(self) -> list[DetectionResult]:
        while (item := self._child.get_nowait()) is not None:
            self._take(item)
        done = sorted(self._pending.values(), key=lambda r: r.seq)
        self._pending.clear()
        return done

    def _take(self, item: tuple[str, Any]) -> None:
        kind, payload = item
        if kind == "error":
            raise DetectionError(f"detection failed: {payload}")
        self._pending[payload.seq] = payload

    def close(self) -> None:
        self._child.close()


def make_detection(kind: str, calibration: ProbeCalibration) -> DetectionPipeline:
    if kind == "process":
        return ProcessDetection(calibration)
    return InlineDetection(calibration)
