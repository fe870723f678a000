"""Inference: ``SpinousProcessDetector.load_default().detect(image) -> Detection``.

The shipped weights live inside the package (``models/detector/weights/spinous_v1.pt``, see
``MODEL_CARD.md`` beside them); nothing is fetched at run time. Torch's intra-op thread count is process-wide;
``load_default`` / ``load`` set it to ``num_threads`` (default 1) so the detector leaves the other core to the
control loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.detector.decode import decode
from models.detector.network import SpinousNet, preprocess
from models.detector.weights import DEFAULT_WEIGHTS, load_weights
from models.errors import SpecError
from models.ultrasound.geometry import ProbeGeometry

FRAME_SHAPE = (480, 640)


@dataclass(frozen=True)
class Detection:
    """The detector's answer for one frame.

    ``x_px``, ``y_px``: continuous pixel coordinates in the 640 × 480 frame (integers at pixel centres) of
    the strongest peak, reported even when ``present`` is False; ``lateral_offset_mm``: probe/image +x offset
    of that peak from the image centre column (319.5), i.e. ``(x_px - 319.5) · 0.125``; ``confidence`` 0–1.
    """

    present: bool
    confidence: float
    x_px: float
    y_px: float
    lateral_offset_mm: float


class SpinousProcessDetector:
    """A loaded heatmap network plus its decision threshold."""

    def __init__(self, net: SpinousNet, threshold: float, meta: dict[str, Any] | None = None) -> None:
        self.net = net.eval()
        self.threshold = threshold
        self.meta = meta or {}
        self.geometry = ProbeGeometry()

    @classmethod
    def load(cls, path: Path, num_threads: int | None = 1) -> SpinousProcessDetector:
        """Load a weights file; ``num_threads`` (if not None) is applied with ``torch.set_num_threads``."""
        if num_threads is not None:
            torch.set_num_threads(num_threads)
        w = load_weights(path)
        return cls(w.net, w.threshold, w.meta)

    @classmethod
    def load_default(cls, num_threads: int | None = 1) -> SpinousProcessDetector:
        """The shipped weights (``models/detector/weights/spinous_v1.pt``)."""
        return cls.load(DEFAULT_WEIGHTS, num_threads)

    def detect(self, image: np.ndarray) -> Detection:
        """Detect in one (480, 640) uint8 frame."""
        return self.detect_batch(image[None])[0]

    def detect_batch(self, images: np.ndarray) -> list[Detection]:
        """Detect in (B, 480, 640) uint8 frames."""
        images = np.asarray(images)
        if images.ndim != 3 or images.shape[1:] != FRAME_SHAPE or images.dtype != np.uint8:
            raise SpecError(
                f"detector input must be uint8 frames of shape (B, 480, 640); got {images.dtype} {images.shape}"
            )
        with torch.inference_mode():
            # Frames that arrive read-only (a shared-memory view) are copied: torch will not wrap them.
            out = self.net(preprocess(torch.from_numpy(np.require(images, requirements=("C", "W")))))
        return [self._detection(p.confidence, p.x_px, p.y_px) for p in decode(out)]

    def detect_small(self, x_small: torch.Tensor) -> list[Detection]:
        """Detect in already block-averaged, normalised input (B, 1, 120, 160) (training/evaluation path)."""
        with torch.inference_mode():
            out = self.net(x_small)
        return [self._detection(p.confidence, p.x_px, p.y_px) for p in decode(out)]

    def _detection(self, confidence: float, x_px: float, y_px: float) -> Detection:
        lateral = float(self.geometry.lateral_mm(x_px))
        return Detection(confidence >= self.threshold, confidence, x_px, y_px, lateral)
