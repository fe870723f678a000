"""Temporal calibration: the lag of the images' timestamps behind the robot's, as PLUS finds it.

PLUS (``vtkPlusTemporalCalibrationAlgo``) takes a position signal of each stream during a periodic motion, keeps
the image ("fixed") signal at its own timestamps, resamples the tracker ("moving") signal linearly at those
timestamps shifted by a candidate offset, normalises both over the window (mean removed, divided by the standard
deviation), and scores the offset by the sum of squared differences (or absolute: SAD). The search is coarse first
(steps of one image period over ±``max_lag_s``), then fine (1 ms steps within three periods of the best), for both
signs of the tracker signal (the two signals' directions need not agree). We add a parabola through the best fine
step and its neighbours for a sub-sample estimate.

Convention: an image stamped ``t`` was taken at ``t − lag_s``, so the image signal at ``t`` matches the probe
signal at ``t − lag_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from controller.errors import CalibrationError
from controller.sensing.calibration import MAX_LAG_S
from controller.types import FloatArray

Metric = Literal["ssd", "sad"]
FINE_STEP_S = 0.001  # PLUS's default sampling resolution
MIN_CORRELATION = 0.8  # below this the image does not follow the probe: no usable wiggle in the images


@dataclass(frozen=True)
class LagEstimate:
    lag_s: float  # an image stamped t was taken at t - lag_s
    correlation: float  # Pearson r of the aligned, normalised signals (1 = identical shape)
    rms_normalised: float  # RMS difference of the aligned normalised signals (PLUS's calibration error, unitless)
    tracker_sign: int  # +1 when the image signal rises with the probe signal, -1 when it falls
    frames: int  # image samples inside the window


def _normalised(values: FloatArray) -> FloatArray:
    std = float(np.std(values, ddof=1))
    if std < 1e-12:
        raise CalibrationError("the wiggle's signal does not change: nothing to correlate; move the probe")
    return (values - values.mean()) / std


def _scores(
    fixed_t: FloatArray,
    fixed: FloatArray,
    moving_t: FloatArray,
    moving: FloatArray,
    offsets_s: FloatArray,
    metric: Metric,
) -> FloatArray:
    """The alignment score (higher is better) of each offset: the moving signal read at fixed_t + offset."""
    out = np.empty(len(offsets_s))
    for i, offset in enumerate(offsets_s):
        resampled = _normalised(np.interp(fixed_t + offset, moving_t, moving))
        diff = fixed - resampled
        out[i] = -np.sum(diff * diff) if metric == "ssd" else -np.sum(np.abs(diff))
    return out


def estimate_lag(
    probe_time_s: FloatArray,
    probe_signal: FloatArray,
    image_time_s: FloatArray,
    image_signal: FloatArray,
    *,
    max_lag_s: float = MAX_LAG_S,
    metric: Metric = "ssd",
    signs: tuple[int, ...] = (1, -1),
) -> LagEstimate:
    """The image lag from the two motion signals (any units: both are normalised). Raises ``CalibrationError``
    naming what is wrong when the recording cannot give a lag (too short, no common motion, lag out of range).

    ``signs``: the directions of the probe signal to try (PLUS tries both; a caller that knows how the image moves
    with the probe passes one, which also keeps a periodic wiggle from aliasing a lag to half a period away)."""
    probe_time_s, probe_signal = np.asarray(probe_time_s, float), np.asarray(probe_signal, float)
    image_time_s, image_signal = np.asarray(image_time_s, float), np.asarray(image_signal, float)
    if len(image_time_s) < 10:
        raise CalibrationError(f"the wiggle gave {len(image_time_s)} usable images; at least 10 are needed")
    # The fixed window: image samples whose shifted instants stay inside the probe record for every offset.
    lo, hi = probe_time_s[0] + max_lag_s, probe_time_s[-1] - max_lag_s
    inside = (image_time_s >= lo) & (image_time_s <= hi)
    if inside.sum() < 10:
        raise CalibrationError(
            f"only {int(inside.sum())} images fall {max_lag_s} s inside the pose record "
            f"({probe_time_s[0]:.2f}–{probe_time_s[-1]:.2f} s); record a longer wiggle (≥ 5 s)"
        )
    fixed_t = image_time_s[inside]
    fixed = _normalised(image_signal[inside])
    period_s = float(np.median(np.diff(fixed_t)))
    best: tuple[float, float, int] | None = None  # score, offset, sign
    for sign in signs:
        moving = sign * probe_signal
        coarse = np.arange(-max_lag_s, max_lag_s + 1e-12, period_s)
        c_scores = _scores(fixed_t, fixed, probe_time_s, moving, coarse, metric)
        around = float(coarse[int(np.argmax(c_scores))])
        fine = np.arange(
            max(around - 3 * period_s, -max_lag_s), min(around + 3 * period_s, max_lag_s) + 1e-12, FINE_STEP_S
        )
        f_scores = _scores(fixed_t, fixed, probe_time_s, moving, fine, metric)
        k = int(np.argmax(f_scores))
        offset = float(fine[k])
        if 0 < k < len(fine) - 1:  # a parabola through the best step and its neighbours
            ym, y0, yp = f_scores[k - 1], f_scores[k], f_scores[k + 1]
            curvature = ym - 2 * y0 + yp
            if curvature < 0:
                offset += FINE_STEP_S * 0.5 * (ym - yp) / curvature
        score = float(f_scores[k])
        if best is None or score > best[0]:
            best = (score, offset, sign)
    assert best is not None
    _, offset, sign = best
    aligned = _normalised(np.interp(fixed_t + offset, probe_time_s, sign * probe_signal))
    correlation = float(np.corrcoef(fixed, aligned)[0, 1])
    lag_s = -float(offset)
    if correlation < MIN_CORRELATION:
        raise CalibrationError(
            f"the image's motion does not follow the probe's (correlation {correlation:.2f}, need ≥ "
            f"{MIN_CORRELATION}): keep the probe in contact over the spine so the target stays in view, and "
            "wiggle again"
        )
    if abs(lag_s) >= max_lag_s - 2 * FINE_STEP_S:
        raise CalibrationError(
            f"the best lag is at the edge of the search ({lag_s * 1e3:.0f} ms, limit ±{max_lag_s * 1e3:.0f} ms): a "
            "lag this large is a wrong clock or stream; check the scanner's time source"
        )
    return LagEstimate(
        lag_s=lag_s,
        correlation=correlation,
        rms_normalised=float(np.sqrt(np.mean((fixed - aligned) ** 2))),
        tracker_sign=sign,
        frames=len(fixed_t),
    )
