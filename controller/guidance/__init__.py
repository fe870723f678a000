"""References for the scan: lateral position from the detector, orientation from the skin, progress along the spine."""

from controller.guidance.lateral import LateralConfig, LateralEstimate, LateralGuidance
from controller.guidance.surface import SurfaceFrame, SurfaceModel
from controller.guidance.sweep import SweepProfile

__all__ = ["LateralConfig", "LateralEstimate", "LateralGuidance", "SurfaceFrame", "SurfaceModel", "SweepProfile"]
