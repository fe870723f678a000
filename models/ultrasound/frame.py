"""What one simulated acquisition returns: the B-mode image plus what is really under the probe."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.ultrasound.geometry import ProbeGeometry

SP_VISIBLE_HALF_WIDTH_MM = 1.0
"""A spinous process counts as in view when the image plane cuts it at least 2 mm wide (the cap is visible)."""


@dataclass(frozen=True)
class SpinousTruth:
    """The spinous process the image plane cuts: the top (most superficial point) of its cross-section."""

    level: str
    row_px: float  # continuous pixel coordinates in the 640 × 480 image (see models.ultrasound.geometry)
    col_px: float
    lateral_mm: float  # probe x of the top; + towards probe/image +x, 0 = image centre line
    depth_mm: float  # probe z of the top
    half_width_mm: float  # lateral half-extent of the cut; small = the plane grazes the process


@dataclass(frozen=True)
class UltrasoundFrame:
    """One B-mode frame.

    ``image`` (480, 640) uint8, row 0 at the probe face; ``geometry`` maps pixels to the probe frame
    (0.125 mm square pixels); ``spinous`` is the ground truth of the spinous process in the plane, or None.
    ``coupled_columns`` (640,) bool marks the scanlines with acoustic contact (``coupled_fraction`` is their
    share); ``force_factor`` is the image-quality factor of the contact force (0 = no signal, 1 = full).
    """

    image: np.ndarray
    geometry: ProbeGeometry
    T_patient_probe: np.ndarray  # (4, 4) [m]
    contact_force_n: float
    spinous: SpinousTruth | None
    coupled_columns: np.ndarray
    force_factor: float

    @property
    def coupled_fraction(self) -> float:
        return float(np.mean(self.coupled_columns))

    @property
    def pixel_spacing_mm(self) -> tuple[float, float]:
        """(row, column) spacing [mm]."""
        return (self.geometry.pixel_mm, self.geometry.pixel_mm)

    @property
    def sp_in_view(self) -> bool:
        """A spinous process is cut at least ``2 × SP_VISIBLE_HALF_WIDTH_MM`` wide and lies inside the image."""
        return self.spinous is not None and self.spinous.half_width_mm >= SP_VISIBLE_HALF_WIDTH_MM
