"""Spinous-process detector: a small ResNet-style heatmap network (torch), its decoding, training and weights.

Input resolution: the 640 × 480 frame averaged over 4 × 4 blocks, i.e. 160 × 120 at 0.5 mm per pixel;
output: a 40 × 30 heatmap (2 mm cells) with a sub-cell offset, decoded to a sub-pixel position in the frame.
Use::

    detector = SpinousProcessDetector.load_default()      # shipped weights; sets torch to 1 thread
    d = detector.detect(frame.image)                      # (480, 640) uint8
    d.present, d.confidence, d.x_px, d.y_px, d.lateral_offset_mm
"""

from models.detector.detector import Detection, SpinousProcessDetector
from models.detector.network import INPUT_HW, NetConfig, SpinousNet
from models.detector.weights import DEFAULT_WEIGHTS, PHYSICS_V2_WEIGHTS, load_weights, save_weights

__all__ = [
    "DEFAULT_WEIGHTS",
    "INPUT_HW",
    "PHYSICS_V2_WEIGHTS",
    "Detection",
    "NetConfig",
    "SpinousNet",
    "SpinousProcessDetector",
    "load_weights",
    "save_weights",
]
