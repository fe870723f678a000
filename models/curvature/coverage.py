"""Which stretch of the spine the sweep imaged with good detections, per level, and where the gaps are.

Frames are binned along the patient's cranial axis y (``bin_mm``, by the probe's position). A bin is *covered*
when at least half of its frames detected a spinous process with a confidence of ``min_confidence`` or more; a
run of uncovered bins inside the imaged spine is a *gap* when it is at least ``MIN_GAP_MM`` long and, where the
spinous-process tips around it are known, at least ``GAP_PITCH_SHARE`` of their spacing. Between two processes the
beam finds no process to detect: in the lumbar spine the interspinous space is 30–45 % of the level pitch (10–15 mm
of 35 mm, the hard world's population scans), which is anatomy, not a stretch left unimaged; a process that was
missed leaves a run of about a pitch and more (the spaces on both sides and the process itself). With named levels, each
level's share of covered bins between the midpoints to its neighbours is given, the levels a gap touches are
named, and planned levels that no spinous process was found for are listed as missing.

The same rule, on the telemetry's ``sweep_y_mm`` and ``detection_confidence``, draws the console's live strip.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.reconstruction.frames import FrameBatch

BIN_MM = 5.0
MIN_GAP_MM = 10.0
GAP_PITCH_SHARE = 0.6  # of the local spacing of the tips: shorter uncovered runs are the space between processes
MIN_CONFIDENCE = 0.5
MIN_GOOD_SHARE = 0.5


@dataclass(frozen=True)
class CoverageGap:
    from_mm: float
    to_mm: float
    levels: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        return {"from_mm": round(self.from_mm, 1), "to_mm": round(self.to_mm, 1), "levels": list(self.levels)}


@dataclass(frozen=True)
class Coverage:
    bin_mm: float
    start_mm: float  # lower edge of the first bin
    covered: np.ndarray  # (n_bins,) bool
    frames: np.ndarray  # (n_bins,) int
    per_level: dict[str, float]  # level -> share of its span covered
    gaps: tuple[CoverageGap, ...]
    missing_levels: tuple[str, ...]

    @property
    def share(self) -> float:
        return float(np.mean(self.covered)) if self.covered.size else 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "bin_mm": self.bin_mm,
            "start_mm": round(self.start_mm, 1),
            "covered": "".join("1" if c else "0" for c in self.covered),  # one character a bin, caudal first
            "share": round(self.share, 3),
            "per_level": {k: round(v, 3) for k, v in self.per_level.items()},
            "gaps": [g.to_json() for g in self.gaps],
            "missing_levels": list(self.missing_levels),
            "rule": (
                f"a {self.bin_mm:g} mm bin is covered when >= {MIN_GOOD_SHARE:.0%} of its frames detected a spinous "
                f"process with confidence >= {MIN_CONFIDENCE}; gaps are uncovered runs >= {MIN_GAP_MM:g} mm and >= "
                f"{GAP_PITCH_SHARE:g} of the spacing of the spinous-process tips around them"
            ),
        }


def _level_spans(tip_y_mm: np.ndarray) -> list[tuple[float, float]]:
    """(low, high) of each tip's level: halfway to its neighbours (half the next pitch at the ends)."""
    spans = []
    n = len(tip_y_mm)
    for k, y in enumerate(tip_y_mm):
        below = (y + tip_y_mm[k - 1]) / 2 if k > 0 else y - (tip_y_mm[1] - y) / 2 if n > 1 else y - 12.0
        above = (y + tip_y_mm[k + 1]) / 2 if k < n - 1 else y + (y - tip_y_mm[k - 1]) / 2 if n > 1 else y + 12.0
        spans.append((float(below), float(above)))
    return spans


def _local_pitch_mm(tip_y_mm: np.ndarray, y_mm: float) -> float:
    """The level pitch around ``y_mm``: the median spacing of the tips over the four intervals nearest to it, so a
    process that was not found (one interval twice as long) does not stretch it; 0 with fewer than two tips."""
    if tip_y_mm.size < 2:
        return 0.0
    spacing = np.diff(tip_y_mm)
    k = int(np.clip(np.searchsorted(tip_y_mm, y_mm) - 1, 0, spacing.size - 1))  # the interval around y
    return float(np.median(spacing[max(0, k - 2) : k + 2]))


def coverage_map(
    tracking: FrameBatch,
    tip_y_mm: Sequence[float] | np.ndarray = (),
    tip_levels: Sequence[str | None] = (),
    planned_levels: Sequence[str] = (),
    bin_mm: float = BIN_MM,
) -> Coverage:
    """The coverage of a sweep (``tracking``: poses and detections), with the named tips caudal → cranial."""
    y = np.asarray(tracking.T_patient_probe[:, 1, 3], dtype=float) * 1000.0
    good = np.asarray(tracking.det_present, bool) & (np.nan_to_num(tracking.det_confidence) >= MIN_CONFIDENCE)
    if y.size == 0:
        return Coverage(bin_mm, 0.0, np.zeros(0, bool), np.zeros(0, int), {}, (), tuple(planned_levels))
    start = float(np.floor(y.min() / bin_mm) * bin_mm)
    index = ((y - start) // bin_mm).astype(int)
    n_bins = int(index.max()) + 1
    frames = np.bincount(index, minlength=n_bins)
    hits = np.bincount(index, weights=good.astype(float), minlength=n_bins)
    covered = (frames > 0) & (hits >= MIN_GOOD_SHARE * np.maximum(frames, 1))
    centres = start + (np.arange(n_bins) + 0.5) * bin_mm
    tips = np.asarray(tip_y_mm, dtype=float)
    names = list(tip_levels) if len(tip_levels) == len(tips) else [None] * len(tips)
    spans = _level_spans(tips) if tips.size else []
    per_level = {}
    for name, (low, high) in zip(names, spans, strict=True):
        inside = (centres >= low) & (centres < high)
        if name is not None:
            per_level[name] = float(np.mean(covered[inside])) if inside.any() else 0.0
    # gaps: uncovered runs inside the spine (between the first and last covered bin)
    gaps = []
    covered_at = np.flatnonzero(covered)
    if covered_at.size:
        run_start = None
        for i in range(int(covered_at[0]), int(covered_at[-1]) + 2):
            uncovered = i <= covered_at[-1] and not covered[i]
            if uncovered and run_start is None:
                run_start = i
            elif not uncovered and run_start is not None:
                low, high = start + run_start * bin_mm, start + i * bin_mm
                if high - low >= max(MIN_GAP_MM, GAP_PITCH_SHARE * _local_pitch_mm(tips, (low + high) / 2)):
                    touched = tuple(
                        str(n) for n, (a, b) in zip(names, spans, strict=True) if n is not None and a < high and b > low
                    )
                    gaps.append(CoverageGap(low, high, touched))
                run_start = None
    found = {n for n in names if n is not None}
    missing = tuple(level for level in planned_levels if found and level not in found)
    return Coverage(bin_mm, start, covered, frames, per_level, tuple(gaps), missing)
