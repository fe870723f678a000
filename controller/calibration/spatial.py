"""Spatial calibration from the wiggle: the lateral pixel spacing, from a fixed target seen from moving probe poses.

The spinous-process tip P is fixed in the robot frame while the probe slides over it. At every image i (taken at
pose T_world_probe_i, read from the pose history at the image's time minus the lag) the calibration maps the
target's pixel to the probe frame, and the probe frame maps P there:

    lateral_sign · (col_i − origin_col) · s_lateral = e_x,i · (P − p_i)      (image x = probe x)
    (row_i − origin_row) · s_axial               = e_z,i · (P − p_i)      (image depth = probe z)
    0                                           = e_y,i · (P − p_i)      (the target is in the image plane)

Linear in the unknowns (s_lateral, P); solved by least squares over all images (``numpy.linalg.lstsq``). The axial
spacing and the origin are held at the calibration's values: a lateral wiggle does not observe them (the origin
trades off with P, and the depth barely changes). Using the full pose, not only the lateral displacement, keeps
the probe's small roll during the wiggle (a tilt moves a deep target across the image) out of the spacing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.errors import CalibrationError
from controller.sensing.calibration import SPACING_RANGE_MM, ProbeCalibration
from controller.types import FloatArray

MIN_LATERAL_SPAN_MM = 4.0  # peak to peak: less and the slope is lost in the detector's noise


@dataclass(frozen=True)
class SpacingFit:
    spacing_lateral_mm: float
    target_world_mm: FloatArray  # (3,) the fixed target P as fitted
    residual_lateral_mm: float  # RMS of the lateral equation's residual
    lateral_span_mm: float  # peak-to-peak of the target's lateral position in the probe frame
    frames: int


def fit_lateral_spacing(
    calibration: ProbeCalibration,
    col_px: FloatArray,
    row_px: FloatArray,
    T_world_probe: FloatArray,
) -> SpacingFit:
    """``col_px``/``row_px``: the target in each source image; ``T_world_probe``: (n, 4, 4) [m] the pose each image
    was taken at."""
    col, row = np.asarray(col_px, float), np.asarray(row_px, float)
    T = np.asarray(T_world_probe, float)
    n = len(col)
    if n < 10:
        raise CalibrationError(f"the wiggle gave {n} images with the target in view; at least 10 are needed")
    p_mm = T[:, :3, 3] * 1e3
    e_x, e_z = T[:, :3, 0], T[:, :3, 2]
    sign = float(calibration.lateral_sign)
    # Unknowns u = (s_lateral, P_x, P_y, P_z) [mm].
    lateral = np.column_stack((sign * (col - calibration.origin_col), -e_x))
    lateral_rhs = -np.einsum("ij,ij->i", e_x, p_mm)
    depth_z = (row - calibration.origin_row) * calibration.spacing_axial_mm
    depth = np.column_stack((np.zeros(n), -e_z))
    depth_rhs = -np.einsum("ij,ij->i", e_z, p_mm) - depth_z
    e_y = T[:, :3, 1]  # the target is seen, so it lies in the image plane (within the beam's thickness)
    in_plane = np.column_stack((np.zeros(n), -e_y))
    in_plane_rhs = -np.einsum("ij,ij->i", e_y, p_mm)
    A = np.vstack((lateral, depth, in_plane))
    b = np.concatenate((lateral_rhs, depth_rhs, in_plane_rhs))
    u, *_ = np.linalg.lstsq(A, b, rcond=None)
    spacing, P = float(u[0]), u[1:]
    x_target = np.einsum("ij,ij->i", e_x, P[None, :] - p_mm)
    span = float(np.ptp(x_target))
    if span < MIN_LATERAL_SPAN_MM:
        raise CalibrationError(
            f"the target moved only {span:.1f} mm across the image during the wiggle (need ≥ {MIN_LATERAL_SPAN_MM} mm "
            "peak to peak): the probe barely moved (stuck on the skin, or too small an amplitude); wiggle with "
            "a larger amplitude (±5 mm) and check the probe slides"
        )
    lo, hi = SPACING_RANGE_MM
    if not lo <= spacing <= hi:
        raise CalibrationError(
            f"the fitted lateral spacing {spacing:.4f} mm/px is outside {lo}–{hi} mm/px: the detections do not "
            "follow one fixed target; check the target stays in view and wiggle again"
        )
    residual = lateral @ u - lateral_rhs
    return SpacingFit(
        spacing_lateral_mm=spacing,
        target_world_mm=P,
        residual_lateral_mm=float(np.sqrt(np.mean(residual**2))),
        lateral_span_mm=span,
        frames=n,
    )


def target_lateral_mm(T_world_probe: FloatArray, target_world_mm: FloatArray) -> FloatArray:
    """(n,) [mm] the fixed target's x in the probe frame at each pose: where the image should see it."""
    T = np.asarray(T_world_probe, float)
    return np.einsum("ij,ij->i", T[:, :3, 0], np.asarray(target_world_mm, float)[None, :] - 1e3 * T[:, :3, 3])
