"""Tracked frames: one B-mode image with the probe pose, force, time and (optionally) the detector's answer.

``TrackedFrame`` is the record the scan worker appends (one per acquired frame); ``FrameBatch`` is the same data
column-wise (``images (N, H, W)``, ``T_patient_probe (N, 4, 4)``, ...), which is what the reconstruction reads,
one chunk at a time. Poses are ``T_patient_probe`` in **metres** in the patient frame P (x to the patient's
right, y cranial, z posterior; see :mod:`models.phantom`) with the probe frame of
:mod:`models.ultrasound.geometry` (x along the aperture = image columns, y elevation = sweep direction,
z depth).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from models.reconstruction.errors import FrameError
from models.ultrasound.geometry import ProbeGeometry


class DetectionLike(Protocol):
    """Anything shaped like :class:`models.detector.Detection` (kept structural so this package needs no torch)."""

    @property
    def present(self) -> bool: ...
    @property
    def confidence(self) -> float: ...
    @property
    def x_px(self) -> float: ...
    @property
    def y_px(self) -> float: ...
    @property
    def lateral_offset_mm(self) -> float: ...


@dataclass(frozen=True)
class FrameDetection:
    """The spinous-process detector's answer for one frame (same fields as :class:`models.detector.Detection`).

    ``x_px``, ``y_px``: continuous pixel coordinates (column, row) of the peak in the 640 × 480 image;
    ``lateral_offset_mm``: probe +x offset of the peak from the image centre line; ``confidence`` in [0, 1].
    """

    present: bool
    confidence: float
    x_px: float
    y_px: float
    lateral_offset_mm: float

    @classmethod
    def of(cls, detection: DetectionLike) -> FrameDetection:
        """Copy the fields of a detector result (``models.detector.Detection`` or anything alike)."""
        return cls(
            bool(detection.present),
            float(detection.confidence),
            float(detection.x_px),
            float(detection.y_px),
            float(detection.lateral_offset_mm),
        )


@dataclass(frozen=True)
class TrackedFrame:
    """One acquired frame: ``image`` (H, W) uint8 (480 × 640 for the default probe), ``T_patient_probe`` (4, 4) [m],
    ``time_s`` [s, scan clock], ``force_n`` [N, probe-axis contact force], ``detection`` (None if the detector did
    not run on this frame)."""

    image: np.ndarray
    T_patient_probe: np.ndarray
    time_s: float
    force_n: float
    detection: FrameDetection | None = None


def check_frame(frame: TrackedFrame, geometry: ProbeGeometry) -> None:
    """Raise :class:`FrameError` naming the field if ``frame`` does not fit ``geometry`` or its pose is not rigid."""
    shape = (geometry.height_px, geometry.width_px)
    image = np.asarray(frame.image)
    if image.shape != shape or image.dtype != np.uint8:
        raise FrameError(f"frame 'image' must be uint8 of shape {shape}; got {image.dtype} {image.shape}")
    T = np.asarray(frame.T_patient_probe, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise FrameError(f"frame 'T_patient_probe' must be a finite (4, 4) transform [m]; got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0.0:
        raise FrameError("frame 'T_patient_probe'[:3, :3] must be a rotation (orthonormal, det +1)")
    if abs(T[:3, 3]).max() > 5.0:
        raise FrameError(
            f"frame 'T_patient_probe' translation {T[:3, 3].round(3).tolist()} is not in metres (|t| <= 5 m allowed)"
        )
    if not np.isfinite(frame.time_s) or not np.isfinite(frame.force_n):
        raise FrameError(f"frame 'time_s' and 'force_n' must be finite; got {frame.time_s}, {frame.force_n}")


@dataclass(frozen=True)
class FrameBatch:
    """N tracked frames column-wise. Detection columns hold NaN (and ``det_present`` False) where the detector did
    not run; ``det_ran`` tells which."""

    images: np.ndarray  # (N, H, W) uint8
    T_patient_probe: np.ndarray  # (N, 4, 4) float64 [m]
    time_s: np.ndarray  # (N,) float64 [s]
    force_n: np.ndarray  # (N,) float64 [N]
    det_ran: np.ndarray  # (N,) bool
    det_present: np.ndarray  # (N,) bool
    det_confidence: np.ndarray  # (N,) float32
    det_x_px: np.ndarray  # (N,) float32, image column
    det_y_px: np.ndarray  # (N,) float32, image row
    det_lateral_mm: np.ndarray  # (N,) float32

    def __len__(self) -> int:
        return len(self.time_s)

    @classmethod
    def from_frames(cls, frames: Sequence[TrackedFrame]) -> FrameBatch:
        """Stack records (not validated here; the writer validates what it stores)."""
        n = len(frames)
        if n == 0:
            return cls.empty()
        det = [f.detection for f in frames]
        nan = np.float32(np.nan)
        return cls(
            images=np.stack([np.asarray(f.image, dtype=np.uint8) for f in frames]),
            T_patient_probe=np.stack([np.asarray(f.T_patient_probe, dtype=float) for f in frames]),
            time_s=np.array([f.time_s for f in frames], dtype=float),
            force_n=np.array([f.force_n for f in frames], dtype=float),
            det_ran=np.array([d is not None for d in det], dtype=bool),
            det_present=np.array([d is not None and d.present for d in det], dtype=bool),
            det_confidence=np.array([nan if d is None else d.confidence for d in det], dtype=np.float32),
            det_x_px=np.array([nan if d is None else d.x_px for d in det], dtype=np.float32),
            det_y_px=np.array([nan if d is None else d.y_px for d in det], dtype=np.float32),
            det_lateral_mm=np.array([nan if d is None else d.lateral_offset_mm for d in det], dtype=np.float32),
        )

    @classmethod
    def empty(cls, shape: tuple[int, int] = (480, 640)) -> FrameBatch:
        f32 = np.zeros(0, dtype=np.float32)
        return cls(
            np.zeros((0, *shape), np.uint8),
            np.zeros((0, 4, 4)),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, bool),
            np.zeros(0, bool),
            f32,
            f32,
            f32,
            f32,
        )

    @classmethod
    def concatenate(cls, batches: Sequence[FrameBatch]) -> FrameBatch:
        if not batches:
            return cls.empty()
        return cls(*(np.concatenate([getattr(b, name) for b in batches]) for name in _COLUMNS))

    def select(self, index: np.ndarray | slice) -> FrameBatch:
        """The frames at ``index`` (a slice, a bool mask or integer indices)."""
        return FrameBatch(*(getattr(self, name)[index] for name in _COLUMNS))

    def without_images(self) -> FrameBatch:
        """The same frames with an empty image array (poses, forces and detections only)."""
        return FrameBatch(np.zeros((len(self), 0, 0), np.uint8), *(getattr(self, n) for n in _COLUMNS[1:]))

    def frame(self, i: int) -> TrackedFrame:
        detection = None
        if self.det_ran[i]:
            detection = FrameDetection(
                bool(self.det_present[i]),
                float(self.det_confidence[i]),
                float(self.det_x_px[i]),
                float(self.det_y_px[i]),
                float(self.det_lateral_mm[i]),
            )
        return TrackedFrame(
            self.images[i], self.T_patient_probe[i], float(self.time_s[i]), float(self.force_n[i]), detection
        )

    def __iter__(self) -> Iterator[TrackedFrame]:
        return (self.frame(i) for i in range(len(self)))


_COLUMNS = (
    "images",
    "T_patient_probe",
    "time_s",
    "force_n",
    "det_ran",
    "det_present",
    "det_confidence",
    "det_x_px",
    "det_y_px",
    "det_lateral_mm",
)
