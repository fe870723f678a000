"""The linear probe and its image: where every pixel is in the probe frame.

**Probe frame** (the probe tip frame the controller uses): origin at the centre of the probe face; z along the
probe axis pointing OUT of the face INTO the patient (image depth); x along the 80 mm aperture (image
columns, image +x = probe +x); y along the 15 mm elevation (the sweep direction: cranial when scanning from the
waist to the neck). With y cranial and z into the back, right-handedness makes probe +x point to the patient's
LEFT: the usual transverse-scan display, with the patient's right on the screen's left.

**Image**: 640 columns × 480 rows (80 mm aperture × 60 mm depth, 0.125 mm square pixels), row 0 at the face.
Continuous pixel coordinates put integer values at pixel centres::

    x_probe = (col - 319.5) · 0.125 mm,   z_probe = (row + 0.5) · 0.125 mm,   y_probe = 0

so column 319.5 is the image centre line, and a lateral offset is ``(col - 319.5) · 0.125`` mm (+ towards
probe +x). :func:`ProbeGeometry.pixel_to_probe_m` and :func:`ProbeGeometry.probe_m_to_pixel` are the two
directions of this map, in metres as the rest of the robot side uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ProbeGeometry:
    """A linear probe's image geometry (defaults: the paper's Sonoptek probe, 640 × 480)."""

    width_px: int = 640
    height_px: int = 480
    pixel_mm: float = 0.125
    elevation_mm: float = 15.0

    @property
    def aperture_mm(self) -> float:
        return self.width_px * self.pixel_mm

    @property
    def depth_mm(self) -> float:
        return self.height_px * self.pixel_mm

    @property
    def centre_col(self) -> float:
        """Continuous column coordinate of the image centre line (319.5 for 640 columns)."""
        return (self.width_px - 1) / 2.0

    def lateral_mm(self, col: np.ndarray | float) -> np.ndarray:
        """Probe x [mm] of continuous column coordinate(s)."""
        return (np.asarray(col, dtype=float) - self.centre_col) * self.pixel_mm

    def depth_of_row_mm(self, row: np.ndarray | float) -> np.ndarray:
        """Probe z [mm] of continuous row coordinate(s)."""
        return (np.asarray(row, dtype=float) + 0.5) * self.pixel_mm

    def pixel_to_probe_m(self, row: np.ndarray | float, col: np.ndarray | float) -> np.ndarray:
        """(..., 3) points [m] in the probe frame for continuous pixel coordinates (row, col)."""
        x = self.lateral_mm(col) / 1000.0
        z = self.depth_of_row_mm(row) / 1000.0
        x, z = np.broadcast_arrays(x, z)
        return np.stack([x, np.zeros_like(x), z], axis=-1)

    def probe_m_to_pixel(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) continuous pixel coordinates of (..., 3) probe-frame points [m] (y is dropped)."""
        p = np.asarray(points_m, dtype=float) * 1000.0
        return p[..., 2] / self.pixel_mm - 0.5, p[..., 0] / self.pixel_mm + self.centre_col

    def pixel_to_patient_m(
        self, T_patient_probe: np.ndarray, row: np.ndarray | float, col: np.ndarray | float
    ) -> np.ndarray:
        """(..., 3) points [m] in the patient frame P for pixels of a frame taken at ``T_patient_probe``."""
        p = self.pixel_to_probe_m(row, col)
        return p @ T_patient_probe[:3, :3].T + T_patient_probe[:3, 3]
