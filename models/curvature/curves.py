"""Curves from a tilt profile: the end vertebrae of a curve are the most tilted ones, so curves run between the
alternating extremes of the tilt along the spine.

A zig-zag (hysteresis) pass over the tilts, caudal to cranial, keeps an extreme once the tilt has turned back from
it by at least ``min_curve_deg``: small wiggles from measurement noise never split a curve, and every reported
curve is at least ``min_curve_deg``. The first and last vertebrae close the outermost curves.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CurveSpan:
    """A curve between two entries of the tilt sequence: ``lower``/``upper`` index (caudal/cranial end vertebra),
    ``angle_deg`` = tilt(upper) - tilt(lower) (+ = convex to the patient's right)."""

    lower: int
    upper: int
    angle_deg: float

    @property
    def convex(self) -> str:
        return "right" if self.angle_deg > 0 else "left"


def turning_points(tilt_deg: np.ndarray, min_curve_deg: float) -> list[int]:
    """Indices (caudal → cranial) of the alternating extremes of ``tilt_deg``; consecutive ones differ by at least
    ``min_curve_deg``. Empty when the tilt never swings that far."""
    t = np.asarray(tilt_deg, dtype=float)
    n = len(t)
    hi = lo = 0  # running extremes of the prefix, until it first swings by min_curve_deg
    i = 1
    while i < n:
        hi = i if t[i] > t[hi] else hi
        lo = i if t[i] < t[lo] else lo
        if t[hi] - t[lo] >= min_curve_deg:
            break
        i += 1
    if i >= n:
        return []
    points, direction, extreme = ([lo], 1, hi) if lo < hi else ([hi], -1, lo)
    for j in range(i + 1, n):
        if direction > 0:
            if t[j] > t[extreme]:
                extreme = j
            elif t[extreme] - t[j] >= min_curve_deg:
                points.append(extreme)
                direction, extreme = -1, j
        elif t[j] < t[extreme]:
            extreme = j
        elif t[j] - t[extreme] >= min_curve_deg:
            points.append(extreme)
            direction, extreme = 1, j
    points.append(extreme)
    return points


def find_curves(tilt_deg: np.ndarray, min_curve_deg: float = 5.0) -> list[CurveSpan]:
    """Curves between consecutive turning points of a caudal → cranial tilt sequence, at least ``min_curve_deg``."""
    points = turning_points(np.asarray(tilt_deg, dtype=float), min_curve_deg)
    spans = []
    for lower, upper in itertools.pairwise(points):
        angle = float(tilt_deg[upper] - tilt_deg[lower])
        if abs(angle) >= min_curve_deg:
            spans.append(CurveSpan(lower, upper, angle))
    return spans
