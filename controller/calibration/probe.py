"""The probe's calibration from one wiggle: the image lag and the lateral pixel spacing, stored as the next version
of the ``ProbeCalibration``.

1. Detect the spinous process in every wiggle image through the calibration in hand and take it back to the
   source image's pixels through that same calibration (the fit then measures the source's own geometry).
2. Lag, coarse: PLUS's alignment of the probe's lateral motion with the target's motion in the image
   (``temporal.estimate_lag``).
3. Lag and spacing, fine: around the coarse lag, the lag whose poses make the fixed-target fit
   (``spatial.fit_lateral_spacing``) fit best (least residual, 1 ms steps and a parabola). The coarse signal
   ignores the probe's small roll as it slides (friction tilts it in phase with the velocity, which moves a deep
   target across the image and biases that lag by ~8 ms in simulation); the fit uses the full pose.
4. Repeat from 1 with the new spacing until it changes by less than ``SPACING_TOLERANCE``: the detector was trained
   on its own grid and reads a target's position in an image resampled through a wrong spacing with a small
   scale error of its own (1.4 % at a 2 % wrong spacing in simulation), which vanishes as the spacing converges.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from controller.calibration.spatial import SpacingFit, fit_lateral_spacing
from controller.calibration.temporal import FINE_STEP_S, LagEstimate, Metric, estimate_lag
from controller.calibration.wiggle import MIN_AMPLITUDE_MM, WiggleRecording
from controller.errors import CalibrationError
from controller.scan.detection import DetectionPipeline, InlineDetection
from controller.sensing.calibration import MAX_LAG_S, ProbeCalibration
from controller.types import FloatArray

MIN_FOUND_FRACTION = 0.7  # of the wiggle's images with the target detected
MIN_MOTION_MM = 2 * MIN_AMPLITUDE_MM * 0.8  # peak to peak of the probe's measured lateral motion
SPACING_TOLERANCE = 1e-3  # relative change of the spacing between rounds that ends the iteration
MAX_ROUNDS = 5
FINE_SEARCH_S = 0.03  # ± around the coarse lag


@dataclass(frozen=True)
class Detections:
    time_s: FloatArray  # (k,) the timestamps of the images the target was found in
    col_px: FloatArray  # (k,) the target in the source image
    row_px: FloatArray
    total: int  # images looked at


@dataclass(frozen=True)
class ProbeCalibrationResult:
    calibration: ProbeCalibration  # the new version (lag_s and spacing_lateral_mm measured)
    previous: ProbeCalibration
    coarse_lag: LagEstimate  # PLUS's estimate, before the fit's refinement
    spacing: SpacingFit  # at the final lag
    rounds: int  # detection rounds until the spacing settled
    probe_motion_mm: float  # peak to peak of the probe's lateral motion

    @property
    def spacing_change_percent(self) -> float:
        return 100.0 * (self.calibration.spacing_lateral_mm / self.previous.spacing_lateral_mm - 1.0)


def check_owner(calibration: ProbeCalibration, robot: str) -> None:
    """Refuse, before anything moves, to calibrate a record that belongs to another robot."""
    if calibration.robot != robot:
        raise CalibrationError(
            f"this probe calibration belongs to robot {calibration.robot!r}, not {robot!r}; start from this "
            "robot's own calibration record (calibrations do not carry over between arms)"
        )


def detect_targets(
    recording: WiggleRecording,
    calibration: ProbeCalibration,
    make_detection: Callable[[ProbeCalibration], DetectionPipeline] = InlineDetection,
) -> Detections:
    """The spinous process in each wiggle image, in source pixels through ``calibration``."""
    pipeline = make_detection(calibration)
    pipeline.start()
    try:
        for image in recording.images:
            pipeline.submit(image)
        results = [pipeline.result(image.seq) for image in recording.images]
    finally:
        pipeline.close()
    found = [r for r in results if r.present]
    cols, rows = calibration.probe_mm_to_pixel(
        np.array([r.lateral_offset_mm for r in found]), np.array([r.depth_mm for r in found])
    )
    return Detections(np.array([r.time_s for r in found]), np.asarray(cols), np.asarray(rows), len(results))


def _fit_at(recording: WiggleRecording, cal: ProbeCalibration, found: Detections, lag_s: float) -> SpacingFit:
    taken = found.time_s - lag_s
    first, last = recording.poses.span_s
    keep = (taken >= first) & (taken <= last)
    poses = np.stack([recording.poses.at(float(t)).T_world_probe for t in taken[keep]])
    return fit_lateral_spacing(cal, found.col_px[keep], found.row_px[keep], poses)


def _refine_lag(recording: WiggleRecording, cal: ProbeCalibration, found: Detections, coarse_s: float) -> float:
    """The lag (within ±FINE_SEARCH_S of ``coarse_s``) whose poses fit the fixed target best."""
    lags = np.arange(max(coarse_s - FINE_SEARCH_S, 0.0), min(coarse_s + FINE_SEARCH_S, MAX_LAG_S) + 1e-12, FINE_STEP_S)
    residuals = np.array([_fit_at(recording, cal, found, float(lag)).residual_lateral_mm for lag in lags])
    k = int(np.argmin(residuals))
    lag = float(lags[k])
    if 0 < k < len(lags) - 1:
        ym, y0, yp = residuals[k - 1], residuals[k], residuals[k + 1]
        curvature = ym - 2 * y0 + yp
        if curvature > 0:
            lag += FINE_STEP_S * 0.5 * (ym - yp) / curvature
    return lag


def calibrate_probe(
    recording: WiggleRecording,
    calibration: ProbeCalibration,
    *,
    robot: str,
    metric: Metric = "ssd",
    make_detection: Callable[[ProbeCalibration], DetectionPipeline] = InlineDetection,
) -> ProbeCalibrationResult:
    check_owner(calibration, robot)
    motion_mm = float(np.ptp(recording.probe_lateral_mm))
    if motion_mm < MIN_MOTION_MM:
        raise CalibrationError(
            f"the probe moved only {motion_mm:.1f} mm peak to peak during the wiggle (need ≥ {MIN_MOTION_MM:.1f} mm): "
            "it stuck on the skin or was held; use more gel, check the arm is free to move, and wiggle again"
        )
    current = calibration
    coarse: LagEstimate | None = None
    spacing: SpacingFit | None = None
    lag_s = 0.0
    rounds = 0
    while rounds < MAX_ROUNDS:
        rounds += 1
        found = detect_targets(recording, current, make_detection)
        if found.total == 0 or len(found.col_px) < MIN_FOUND_FRACTION * found.total:
            raise CalibrationError(
                f"the spinous process was found in {len(found.col_px)} of {found.total} wiggle images (need ≥ "
                f"{MIN_FOUND_FRACTION:.0%}): place the probe over the spine (a lumbar spinous process) and wiggle again"
            )
        image_signal = current.lateral_sign * found.col_px  # the target's position along the probe's x
        coarse = estimate_lag(
            recording.pose_time_s,
            recording.probe_lateral_mm,
            found.time_s,
            image_signal,
            max_lag_s=MAX_LAG_S,
            metric=metric,
            signs=(-1,),  # the target moves across the image against the probe's own motion
        )
        if coarse.lag_s < -0.005:
            raise CalibrationError(
                f"the images appear {-coarse.lag_s * 1e3:.0f} ms before the probe's motion (a negative lag): the "
                "scanner's clock runs ahead of the robot's; synchronise the clocks and calibrate again"
            )
        lag_s = _refine_lag(recording, current, found, max(coarse.lag_s, 0.0))
        spacing = _fit_at(recording, current, found, lag_s)
        change = spacing.spacing_lateral_mm / current.spacing_lateral_mm - 1.0
        current = replace(current, spacing_lateral_mm=spacing.spacing_lateral_mm)
        if abs(change) < SPACING_TOLERANCE:
            break
    assert coarse is not None and spacing is not None
    if not math.isfinite(lag_s) or lag_s > MAX_LAG_S:
        raise CalibrationError(f"the measured lag {lag_s * 1e3:.0f} ms is above {MAX_LAG_S * 1e3:.0f} ms")
    method = (
        f"wiggle ({motion_mm:.1f} mm p-p): lag by {metric.upper()} alignment (PLUS, r = {coarse.correlation:.3f}, "
        f"{coarse.lag_s * 1e3:.1f} ms) refined by the fixed-target fit; lateral spacing from that fit "
        f"(residual {spacing.residual_lateral_mm:.2f} mm, {spacing.frames} images, {rounds} detection rounds)"
    )
    new = calibration.with_values(
        lag_s=max(float(lag_s), 0.0), spacing_lateral_mm=float(spacing.spacing_lateral_mm), method=method
    )
    return ProbeCalibrationResult(new, calibration, coarse, spacing, rounds, motion_mm)
