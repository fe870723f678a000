"""Accuracy of a detector on labelled frames (held-out phantoms): the issue's metrics.

- **present frames**: a spinous process is visible and the plane cuts it at least 2 mm wide;
- **frames between vertebrae**: no spinous process in the image plane at all;
- frames that only graze a process (cut < 2 mm wide) count for neither.

``within_4mm_fraction``: present frames detected (confidence ≥ threshold) with a lateral error ≤ 4 mm (0.05 of
the image width), misses count as failures; ``median_/p95_lateral_error_mm`` over the detected present frames;
``false_detection_rate``: frames between vertebrae on which a spinous process is reported.

The detector runs on the frame sets' stored 4 × 4 block means, which is exactly what it computes from a full
frame up to rounding to 8 bits (the CI test of the shipped weights uses the full-frame path).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

from models.detector.data import FrameSet
from models.detector.detector import SpinousProcessDetector
from models.detector.network import normalise_small
from models.ultrasound.frame import SP_VISIBLE_HALF_WIDTH_MM
from models.ultrasound.geometry import ProbeGeometry


@dataclass(frozen=True)
class EvalResult:
    within_4mm_fraction: float
    median_lateral_error_mm: float
    p95_lateral_error_mm: float
    false_detection_rate: float
    frames: int
    present_frames: int
    between_frames: int
    detected_fraction: float  # of present frames

    def to_json(self) -> dict[str, float | int]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def run_detector(detector: SpinousProcessDetector, frames: FrameSet, batch: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(present (N,) bool, x_px (N,)) of the detector on a frame set's block-averaged images."""
    present, xs = [], []
    for start in range(0, len(frames), batch):
        x = torch.from_numpy(frames.images[start : start + batch]).to(torch.float32).unsqueeze(1)
        for d in detector.detect_small(normalise_small(x)):
            present.append(d.present)
            xs.append(d.x_px)
    return np.array(present), np.array(xs)


def score(frames: FrameSet, present: np.ndarray, x_px: np.ndarray) -> EvalResult:
    """The metrics for detector outputs ``present``/``x_px`` on ``frames``."""
    pixel_mm = ProbeGeometry().pixel_mm
    is_present = frames.visible & (frames.half_width_mm >= SP_VISIBLE_HALF_WIDTH_MM)
    between = np.isnan(frames.col_px)
    err = np.abs(x_px - frames.col_px) * pixel_mm
    hits = is_present & present
    errors = err[hits]
    n_present = int(is_present.sum())
    return EvalResult(
        within_4mm_fraction=float(np.sum(hits & (err <= 4.0)) / max(n_present, 1)),
        median_lateral_error_mm=float(np.median(errors)) if errors.size else float("nan"),
        p95_lateral_error_mm=float(np.percentile(errors, 95)) if errors.size else float("nan"),
        false_detection_rate=float(np.sum(present & between) / max(int(between.sum()), 1)),
        frames=len(frames),
        present_frames=n_present,
        between_frames=int(between.sum()),
        detected_fraction=float(hits.sum() / max(n_present, 1)),
    )


def evaluate(detector: SpinousProcessDetector, frames: FrameSet) -> EvalResult:
    present, x_px = run_detector(detector, frames)
    return score(frames, present, x_px)
