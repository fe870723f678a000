"""The spinous-process line: detections + probe poses → points in the patient frame → a smooth line and the tips.

Each frame's detection is a pixel (column, row) in the image; with the frame's pose it is a point in P
(x right, y cranial, z posterior). Along the sweep these points trace the spinous processes: a robust
local-linear fit x(y) (Gaussian kernel, Tukey-biweight reweighting against false detections) gives the line and
its tilt. The **tips** are where the traced process is most posterior (most superficial): in the thorax each
inclined process appears as a "tooth" whose depth falls towards its tip, in the lumbar spine each broad process is
a separate run of detections; both have their tip at a local maximum of z.

Tilt convention (that of ``truth.json``): the tilt of the line at a point is the angle between patient +x and the
normal to the line, positive when the normal's right end is cranial; a curve convex to the right has
``tilt(upper end) - tilt(lower end) > 0``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from models.reconstruction.frames import FrameBatch
from models.ultrasound.geometry import ProbeGeometry


@dataclass(frozen=True)
class SpinousConfig:
    min_confidence: float = 0.5
    bandwidth_mm: float = 8.0  # Gaussian kernel of the local-linear fit (σ)
    grid_step_mm: float = 1.0
    robust_iterations: int = 3
    tip_gap_mm: float = 8.0  # no detection over this stretch of the sweep ends a process's run
    tip_short_gap_mm: float = 2.5  # ... so does a shorter gap after which the trace rises again (lumbar processes)
    tip_jump_mm: float = 2.5  # the depth rising by this much (cranially) starts the next process's run
    tip_min_points: int = 3
    tip_min_run_mm: float = 1.5
    tip_plateau_mm: float = 1.0
    tip_depth_outlier_mm: float = 3.0  # off the running median of 5 consecutive depths by more: a false detection
    shaft_skip_mm: float = 2.0  # the shaft is traced from this far cranial of the tip ...
    shaft_min_mm: float = 4.0  # ... over at least this much y ...
    shaft_min_slope: float = 0.15  # ... and must descend at least this steeply (dz/dy) ...
    shaft_min_descent_mm: float = 8.0  # ... and this far in all
    tip_valley_mm: float = 2.0  # a run whose trace goes this much deeper and back between two crests is two processes
    tip_crests_mm: float = 5.0  # ... if the two crests are this close in depth (neighbouring tips are)
    tip_min_spacing_mm: float = 10.0  # closest two tips can be (T1–T3 of a small spine are ~14 mm apart)
    tip_max_offset_mm: float = 5.0  # points this far off the line (laterally) are not the process's trace


@dataclass(frozen=True)
class SpinousPoints:
    """Detected spinous-process points in acquisition order: ``points_mm`` (M, 3) in P, ``depth_mm`` (M,) below the
    probe face, ``probe_y_mm`` (M,) the probe's cranial position, ``frame`` (M,) frame index, ``confidence`` (M,)."""

    points_mm: np.ndarray
    depth_mm: np.ndarray
    probe_y_mm: np.ndarray
    frame: np.ndarray
    confidence: np.ndarray

    def __len__(self) -> int:
        return len(self.frame)


@dataclass(frozen=True)
class SpinousLine:
    """The fitted line on a regular y grid: ``x_mm(y)``, ``slope`` dx/dy, ``tilt_deg``, ``support`` (kernel weight
    of the data near each y; ~0 in gaps), and the robust weight of every point (0 = rejected as false)."""

    y_mm: np.ndarray
    x_mm: np.ndarray
    slope: np.ndarray
    support: np.ndarray
    point_weight: np.ndarray
    point_offset_mm: np.ndarray  # every point's x minus the line's at its y [mm]

    @property
    def tilt_deg(self) -> np.ndarray:
        return np.degrees(np.arctan2(-self.slope, 1.0))

    def x_at(self, y_mm: np.ndarray | float) -> np.ndarray:
        return np.interp(y_mm, self.y_mm, self.x_mm)

    def tilt_at(self, y_mm: np.ndarray | float) -> np.ndarray:
        return np.interp(y_mm, self.y_mm, self.tilt_deg)


@dataclass(frozen=True)
class Tips:
    """Spinous-process tips, caudal to cranial: ``xy_mm`` (K, 2), ``z_mm`` (K,), ``tilt_deg`` (K,) of the chord from
    the tip below to the tip above (one-sided at the ends: the definition of ``truth.json``). ``shaft`` (K, 2):
    the line z = a + b·y [mm] traced by the process's shaft cranially of its tip (the back edge of the process on
    its way to the laminae), NaN where the run shows no shaft (lumbar processes point straight back)."""

    xy_mm: np.ndarray
    z_mm: np.ndarray
    tilt_deg: np.ndarray
    shaft: np.ndarray

    def __len__(self) -> int:
        return len(self.z_mm)


def spinous_points(tracking: FrameBatch, geometry: ProbeGeometry, config: SpinousConfig) -> SpinousPoints:
    """Points in P of the frames whose detection is present with at least ``min_confidence``."""
    ok = tracking.det_present & (tracking.det_confidence >= config.min_confidence)
    ok &= np.isfinite(tracking.det_x_px) & np.isfinite(tracking.det_y_px)
    index = np.flatnonzero(ok)
    T = tracking.T_patient_probe[index]
    p_probe = np.stack(
        [
            geometry.lateral_mm(tracking.det_x_px[index]),
            np.zeros(index.size),
            geometry.depth_of_row_mm(tracking.det_y_px[index]),
        ],
        axis=1,
    )
    points = np.einsum("nij,nj->ni", T[:, :3, :3], p_probe) + T[:, :3, 3] * 1000.0
    return SpinousPoints(
        points, p_probe[:, 2], T[:, 1, 3] * 1000.0, index, tracking.det_confidence[index].astype(float)
    )


def _local_linear(
    y: np.ndarray, x: np.ndarray, w: np.ndarray, grid: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted local-linear regression of x on y at ``grid``: (value, slope, kernel support)."""
    d = y[None, :] - grid[:, None]  # (G, N)
    k = np.exp(-0.5 * (d / h) ** 2) * w[None, :]
    s0, s1, s2 = k.sum(1), (k * d).sum(1), (k * d * d).sum(1)
    t0, t1 = (k * x).sum(1), (k * d * x).sum(1)
    det = s0 * s2 - s1 * s1
    ok = det > 1e-9 * np.maximum(s0, 1e-12) ** 2
    value = np.where(ok, (s2 * t0 - s1 * t1) / np.where(ok, det, 1.0), t0 / np.maximum(s0, 1e-12))
    slope = np.where(ok, (s0 * t1 - s1 * t0) / np.where(ok, det, 1.0), 0.0)
    return value, slope, s0


def fit_line(points: SpinousPoints, config: SpinousConfig) -> SpinousLine:
    """Robust local-linear fit of x(y) through the points (false detections are weighted out)."""
    y, x = points.points_mm[:, 1], points.points_mm[:, 0]
    h = config.bandwidth_mm
    grid = np.arange(np.floor(y.min()), np.ceil(y.max()) + 1e-9, config.grid_step_mm)
    w = np.ones_like(y)
    for _ in range(config.robust_iterations):
        value, slope, support = _local_linear(y, x, w, grid, h)
        residual = x - np.interp(y, grid, value)
        scale = max(1.4826 * float(np.median(np.abs(residual[w > 0]))), 0.5)
        u = residual / (4.685 * scale)
        w = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
    value, slope, support = _local_linear(y, x, w, grid, h)
    offset = x - np.interp(y, grid, value)
    return SpinousLine(grid, value, slope, support / (np.sqrt(2.0 * np.pi) * h), w, offset)


def find_tips(points: SpinousPoints, line: SpinousLine, config: SpinousConfig) -> Tips:
    """Split the trace into one run per process and take each run's tip; caudal to cranial.

    The trace is walked in acquisition order (the probe moves cranially). A run ends at a gap in the probe's
    position (between lumbar processes) or where the depth jumps up (a thoracic process's shaft dives under the tip
    of the process above). A run's tip is its shallowest plateau (points within ``tip_plateau_mm`` of its least
    depth). Points more than ``tip_max_offset_mm`` off the line and depth outliers (a false detection that happens
    to lie on the line) are left out. Not the line fit's own rejections: its weights are tuned to the shafts, which
    make most of the trace, and where a rotated vertebra's shaft runs obliquely its tip sits 2–3 mm to the side of
    them and would be lost with them.
    """
    keep = np.abs(line.point_offset_mm) <= config.tip_max_offset_mm
    order = np.argsort(points.frame[keep], kind="stable")
    p = points.points_mm[keep][order]
    depth = points.depth_mm[keep][order]
    sweep_y = points.probe_y_mm[keep][order]
    if len(p) >= 5:
        steady = np.abs(depth - ndimage.median_filter(depth, size=5, mode="nearest")) <= config.tip_depth_outlier_mm
        p, depth, sweep_y = p[steady], depth[steady], sweep_y[steady]
    n = len(p)
    if n < config.tip_min_points:
        return Tips(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 2)))
    cut = [0]
    for i in range(n - 1):
        gap = sweep_y[i + 1] - sweep_y[i]
        before = np.median(depth[max(i - 2, cut[-1]) : i + 1])
        after = np.median(depth[i + 1 : i + 4])
        rising = gap > config.tip_short_gap_mm and _slope(sweep_y[i + 1 : i + 5], depth[i + 1 : i + 5]) < -0.3
        if gap > config.tip_gap_mm or after < before - config.tip_jump_mm or rising:
            cut.append(i + 1)
    cut.append(n)
    cut = [c for a, b in itertools.pairwise(cut) for c in (a, *(a + v for v in _valleys(depth[a:b], config)))] + [n]
    xy, z, shaft = [], [], []
    for a, b in itertools.pairwise(cut):
        if b - a < config.tip_min_points or sweep_y[b - 1] - sweep_y[a] < config.tip_min_run_mm:
            continue  # a stray detection or a grazing cut, not a process
        run_depth = depth[a:b]
        plateau = np.flatnonzero(run_depth <= run_depth.min() + config.tip_plateau_mm) + a
        tip = [float(np.median(p[plateau, 0])), float(np.median(p[plateau, 1]))]
        xy.append(tip)
        z.append(float(np.median(p[plateau, 2])))
        shaft.append(_shaft(p[a:b], tip[1], config))
    xy_a = np.array(xy, dtype=float).reshape(-1, 2)
    order_y = np.argsort(xy_a[:, 1], kind="stable")
    z_a = np.array(z, dtype=float)[order_y]
    shaft_a = np.array(shaft, dtype=float).reshape(-1, 2)[order_y]
    keep_i = _merge_close(xy_a[order_y], z_a, config.tip_min_spacing_mm)
    xy_k = xy_a[order_y][keep_i]
    return Tips(xy_k, z_a[keep_i], chord_tilts_deg(xy_k), shaft_a[keep_i])


def _valleys(depth: np.ndarray, config: SpinousConfig) -> list[int]:
    """Where one run holds two crests: the indices of the valleys between them (the trace ``tip_valley_mm`` deeper
    than the crest on either side, the crests within ``tip_crests_mm`` of each other), recursively. Two lumbar
    processes close together can leave no gap in the sweep and no sudden rise between them, only the trace
    sinking between the two tips and rising again. A bump on a thoracic shaft on its way down is no tip: it lies
    far deeper than the tip it leaves."""
    n = len(depth)
    if n < 2 * config.tip_min_points + 1:
        return []
    smooth = ndimage.median_filter(depth, size=min(5, n), mode="nearest")
    shallowest_before = np.minimum.accumulate(smooth)
    shallowest_after = np.minimum.accumulate(smooth[::-1])[::-1]
    depth_of_valley = np.minimum(smooth - shallowest_before, smooth - shallowest_after)
    depth_of_valley[np.abs(shallowest_before - shallowest_after) > config.tip_crests_mm] = 0.0
    inner = slice(config.tip_min_points, n - config.tip_min_points)
    m = int(np.argmax(depth_of_valley[inner])) + config.tip_min_points
    if depth_of_valley[m] < config.tip_valley_mm:
        return []
    return [*_valleys(depth[:m], config), m, *(m + v for v in _valleys(depth[m:], config))]


def _shaft(run: np.ndarray, tip_y: float, config: SpinousConfig) -> tuple[float, float]:
    """(a, b) of z = a + b·y through the run's points cranial of the tip plateau, if they descend like a shaft."""
    part = run[run[:, 1] > tip_y + config.shaft_skip_mm]
    if len(part) < 4 or np.ptp(part[:, 1]) < config.shaft_min_mm:
        return (np.nan, np.nan)
    b, a = np.polyfit(part[:, 1], part[:, 2], 1)
    descent = -b * float(np.ptp(part[:, 1]))
    if b > -config.shaft_min_slope or descent < config.shaft_min_descent_mm:
        return (np.nan, np.nan)  # a lumbar process's rounded edge, not a shaft on its way to the laminae
    return (float(a), float(b))


def _slope(y: np.ndarray, depth: np.ndarray) -> float:
    """d(depth)/dy of a few points (0 if they do not span any y)."""
    if len(y) < 2 or np.ptp(y) < 1e-6:
        return 0.0
    return float(np.polyfit(y, depth, 1)[0])


def _merge_close(xy: np.ndarray, z: np.ndarray, min_spacing_mm: float) -> list[int]:
    """Tips closer than ``min_spacing_mm`` along y are one process split by a missed stretch: keep the shallower."""
    keep: list[int] = []
    for i in range(len(z)):
        if keep and xy[i, 1] - xy[keep[-1], 1] < min_spacing_mm:
            if z[i] > z[keep[-1]]:
                keep[-1] = i
            continue
        keep.append(i)
    return keep


def chord_tilts_deg(xy_mm: np.ndarray) -> np.ndarray:
    """Tilt at each tip (caudal → cranial order) of the normal to the chord from the tip below to the tip above."""
    n = len(xy_mm)
    if n < 2:
        return np.zeros(n)
    below = xy_mm[np.maximum(np.arange(n) - 1, 0)]
    above = xy_mm[np.minimum(np.arange(n) + 1, n - 1)]
    d = above - below
    return np.degrees(np.arctan2(-d[:, 0], d[:, 1]))
