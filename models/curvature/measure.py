"""Automatic curvature measurement: spinous-process angle (SPA) and Cobb estimate of every curve, top to bottom.

Pipeline (each step in its own module):

1. :mod:`~models.curvature.spinous` — detections + poses → the spinous-process line and its tips (chord tilts);
   crests of the trace at the laminae's depth below the last process (the sacrum) are not tips.
2. :mod:`~models.curvature.vertebrae` — the coronal image's bone map → posterior arches → each vertebra's tilt
   from its mirror symmetry. Where no arch is visible (deep tissue: laminae beyond the 6 cm image), a
   spinous-process tip stands in for its vertebra.
3. :mod:`~models.curvature.cleaning` — tilts that disagree with their neighbours by more than ``outlier_deg``
   are measured again in a narrow range around the neighbours' value; the second look is kept only if it mirrors
   better than the first (an end vertebra disagrees with its neighbours by being one). Tilts of poor symmetry are
   not trusted.
4. :mod:`~models.curvature.curves` — curves between the alternating extremes of the vertebral tilt: the end
   vertebrae are the most tilted ones. **Cobb estimate** = tilt(upper end) - tilt(lower end).
5. :mod:`~models.curvature.levels` — arch ↔ tip association (every arch found, its tilt trusted or not) and level
   names. **SPA** of a curve = tilt of the spinous-process line at the tips of the same end vertebrae (chord from
   the tip below to the tip above, as in ``truth.json``). If an end vertebra's tip is not known for sure, it is
   interpolated from the neighbouring processes' arch–tip offsets and the curve says so (``spa_source``
   'tips-interpolated'); with fewer than two tips the line's own tangent is used ('line').

Signs: + = convex to the patient's right (x of frame P). If no vertebral tilt can be measured at all, curves come
from the spinous line alone (``cobb_deg`` None).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.curvature.cleaning import clean_tilts
from models.curvature.curves import find_curves
from models.curvature.errors import CurvatureError
from models.curvature.levels import associate, predicted_arch_y, tip_names
from models.curvature.spinous import (
    SpinousConfig,
    SpinousLine,
    Tips,
    chord_tilts_deg,
    find_tips,
    fit_line,
    spinous_points,
)
from models.curvature.vertebrae import (
    LaminaDepth,
    SymmetryTilt,
    VertebraConfig,
    VertebraTilt,
    bone_map,
    centre_line,
    find_arches,
    lamina_depth,
    scaled_to_pitch,
)
from models.reconstruction.coronal import CoronalImage
from models.reconstruction.frames import FrameBatch
from models.spine_levels import LEVEL_NAMES
from models.ultrasound.geometry import ProbeGeometry

CURVATURE_SCHEMA = "sonospine.curvature/1"


@dataclass(frozen=True)
class CurvatureConfig:
    spinous: SpinousConfig = field(default_factory=SpinousConfig)
    vertebrae: VertebraConfig = field(default_factory=VertebraConfig)
    min_curve_deg: float = 5.0  # smaller swings of the tilt are not curves
    min_score: float = 0.6  # symmetry below this: the vertebra's tilt is not trusted
    outlier_deg: float = 8.0
    levels: tuple[str, ...] | None = LEVEL_NAMES  # what the scan covers, cranial first; None: do not name levels
    min_tip_height_mm: float = 8.0  # a crest of the trace less far behind the laminae is not a spinous process


@dataclass(frozen=True)
class MeasuredVertebra:
    """A vertebra whose tilt was measured: centre (x, y) [mm], tilt [deg], symmetry score, 'arch' or 'tip', its
    spinous-process tip (index into ``CurvatureResult.tips``, -1 unknown) and level name (None unknown)."""

    x_mm: float
    y_mm: float
    tilt_deg: float
    score: float
    source: str
    tip: int
    level: str | None
    tip_in_run: bool = False  # its tip continues a run of consecutive arch–tip pairs (see _in_consecutive_run)


@dataclass(frozen=True)
class MeasuredCurve:
    """One curve. ``upper_mm``/``lower_mm``: cranial position (y in P) of the end vertebrae; angles signed
    (+ = convex to the patient's right); ``spa_source``: 'tips' (chords at the end vertebrae's tips) or 'line'."""

    upper_mm: float
    lower_mm: float
    upper_level: str | None
    lower_level: str | None
    cobb_deg: float | None
    spa_deg: float
    spa_source: str

    @property
    def convex(self) -> str:
        angle = self.cobb_deg if self.cobb_deg is not None else self.spa_deg
        return "right" if angle > 0 else "left"

    @property
    def levels(self) -> list[str] | None:
        if self.upper_level is None or self.lower_level is None:
            return None
        return [self.upper_level, self.lower_level]


@dataclass(frozen=True)
class CurvatureResult:
    curves: tuple[MeasuredCurve, ...]  # top to bottom
    vertebrae: tuple[MeasuredVertebra, ...]  # caudal to cranial
    tips: Tips
    line: SpinousLine
    levels_identified: bool
    notes: tuple[str, ...]
    tip_levels: tuple[str | None, ...] = ()  # the name of each tip (caudal → cranial), None where unknown
    level_method: str = "count"  # how the names were found (models.curvature.levels)

    @property
    def max_cobb_deg(self) -> float | None:
        values = [abs(c.cobb_deg) for c in self.curves if c.cobb_deg is not None]
        return max(values) if values else None

    def _tip_names(self) -> tuple[str | None, ...]:
        return self.tip_levels if len(self.tip_levels) == len(self.tips) else (None,) * len(self.tips)

    def to_json(self) -> dict[str, Any]:
        def r(v: float | None, nd: int = 2) -> float | None:
            return None if v is None else round(float(v), nd)

        return {
            "schema": CURVATURE_SCHEMA,
            "frame": "patient frame P [mm]: x to the patient's right, y cranial; angles + = convex right",
            "curves": [
                {
                    "upper_mm": r(c.upper_mm, 1),
                    "lower_mm": r(c.lower_mm, 1),
                    "levels": c.levels,
                    "convex": c.convex,
                    "cobb_estimate_deg": r(c.cobb_deg),
                    "spa_deg": r(c.spa_deg),
                    "spa_source": c.spa_source,
                }
                for c in self.curves
            ],
            "max_cobb_estimate_deg": r(self.max_cobb_deg),
            "levels_identified": self.levels_identified,
            "vertebrae": [
                {
                    "x_mm": r(v.x_mm, 1),
                    "y_mm": r(v.y_mm, 1),
                    "tilt_deg": r(v.tilt_deg),
                    "score": r(v.score, 3),
                    "source": v.source,
                    "level": v.level,
                }
                for v in self.vertebrae
            ],
            "level_method": self.level_method,
            "spinous_tips": [
                {"x_mm": r(xy[0], 1), "y_mm": r(xy[1], 1), "tilt_deg": r(t), "level": name}
                for xy, t, name in zip(self.tips.xy_mm, self.tips.tilt_deg, self._tip_names(), strict=True)
            ],
            "notes": list(self.notes),
        }


def _pitch_mm(tips: Tips) -> float:
    return float(np.median(np.diff(tips.xy_mm[:, 1]))) if len(tips) >= 2 else 25.0


def _behind_laminae(tips: Tips, lamina: LaminaDepth, min_height_mm: float, pitch: float) -> tuple[Tips, int]:
    """The tips without the crests at the caudal end that stand less than ``min_height_mm`` behind the laminae
    (their median depth within half a pitch, where seen), and how many were left out. A spinous process stands
    20–30 mm behind its laminae; a crest at their depth below the last process is the sacrum or L5's laminae
    caught by the detector, and counted as a process it would shift every level's name by one. Only the caudal
    end: higher up, a rotated vertebra's tip can lie in the laminae's band and read as their depth."""
    dropped = 0
    for y, z_tip in zip(tips.xy_mm[:, 1], tips.z_mm, strict=True):
        z = lamina.around(float(y), 0.5 * pitch)
        if z is None or z_tip - z >= min_height_mm:
            break
        dropped += 1
    if dropped == 0:
        return tips, 0
    keep = np.arange(len(tips)) >= dropped
    xy = tips.xy_mm[keep]
    return Tips(xy, tips.z_mm[keep], chord_tilts_deg(xy), tips.shaft[keep]), dropped


def _anchors(arches: np.ndarray, tips: Tips, pitch: float) -> list[tuple[float, str, int]]:
    """(y, source, tip index or -1) of the places to measure: every arch, plus the tips inside stretches of more
    than 1.8 pitches without an arch, at least half a pitch from the arches around (where the posterior arches are
    out of view, deep under the skin, the tip stands in for its vertebra; one arch missed among visible ones is not
    replaced)."""
    anchors = [(float(y), "arch", -1) for y in arches]
    edges = np.concatenate([[-np.inf], np.sort(arches), [np.inf]])
    for k, (_, y) in enumerate(tips.xy_mm):
        i = int(np.searchsorted(edges, y))
        below, above = edges[i - 1], edges[i]
        if above - below > 1.8 * pitch and min(y - below, above - y) > 0.5 * pitch:
            anchors.append((float(y), "tip", k))
    return sorted(anchors)


def _assign_leftovers(
    measured: list[VertebraTilt], tip_of: list[int], arch_rows: list[int], predicted: np.ndarray, pitch: float
) -> None:
    """An arch the monotone assignment left out takes the free tip whose shaft leads closest to it (within 0.75
    pitch) among the tips between its assigned neighbours' tips, so that a single inconsistent arch does not cost
    its curve the tip-based SPA and cannot take a tip out of order."""
    for pos, i in enumerate(arch_rows):
        if tip_of[i] >= 0:
            continue
        below = max((tip_of[r] for r in arch_rows[:pos] if tip_of[r] >= 0), default=-1)
        above = min((tip_of[r] for r in arch_rows[pos + 1 :] if tip_of[r] >= 0), default=len(predicted))
        candidates = np.arange(below + 1, above)
        if candidates.size == 0:
            continue
        misfit = np.abs(predicted[candidates] - measured[i].y_mm)
        best = int(np.argmin(misfit))
        if misfit[best] <= 0.75 * pitch:
            tip_of[i] = int(candidates[best])


def _in_consecutive_run(tip_of: list[int], arch_rows: list[int]) -> set[int]:
    """The arch rows whose tip continues a run: the arch below has the tip below and the arch above the tip above
    (an end of the list, or a neighbour without a tip, neither confirms nor contradicts; one side must confirm).
    An arch in such a run has its tip from the count of levels, not only from its own shaft's prediction, which
    runs long or short by a fraction of a level over a whole stretch of the thorax."""

    def neighbour(pos: int, expected: int) -> bool | None:
        if not 0 <= pos < len(arch_rows) or tip_of[arch_rows[pos]] < 0:
            return None
        return tip_of[arch_rows[pos]] == expected

    sure = set()
    for pos, i in enumerate(arch_rows):
        k = tip_of[i]
        if k < 0:
            continue
        below, above = neighbour(pos - 1, k - 1), neighbour(pos + 1, k + 1)
        if below is not False and above is not False and (below or above):
            sure.add(i)
    return sure


def _narrow(config: VertebraConfig) -> VertebraConfig:
    return VertebraConfig(**{**config.__dict__, "search_deg": 5.0, "max_offset_mm": 4.0})


def measure_curvature(
    tracking: FrameBatch,
    coronal: CoronalImage | None,
    geometry: ProbeGeometry | None = None,
    config: CurvatureConfig | None = None,
) -> CurvatureResult:
    """Measure every curve from the frames' detections and poses and the coronal image (see the module docstring).

    ``tracking``: the frames' poses and detections (images not needed); ``coronal``: from
    :func:`models.reconstruction.coronal.project_coronal` (None: spinous-process line only).
    """
    cfg = config or CurvatureConfig()
    g = geometry or ProbeGeometry()
    notes: list[str] = []
    points = spinous_points(tracking, g, cfg.spinous)
    if len(points) < 10:
        raise CurvatureError(
            f"only {len(points)} frames have a spinous-process detection (confidence >= "
            f"{cfg.spinous.min_confidence}); at least 10 are needed to trace the spine"
        )
    line = fit_line(points, cfg.spinous)
    tips = find_tips(points, line, cfg.spinous)
    pitch = _pitch_mm(tips)
    if coronal is not None:
        vcfg = scaled_to_pitch(cfg.vertebrae, pitch)
        cfg = CurvatureConfig(**{**cfg.__dict__, "vertebrae": vcfg})
        bones = bone_map(coronal, cfg.vertebrae)
        x_centre = centre_line(bones, line.x_at(bones.y_mm), cfg.vertebrae)
        lamina = lamina_depth(coronal, bones, x_centre, cfg.vertebrae)
        tips, dropped = _behind_laminae(tips, lamina, cfg.min_tip_height_mm, pitch)
        if dropped:
            notes.append(
                f"{dropped} crest(s) of the trace at the laminae's depth below the last process were not taken for "
                "spinous processes"
            )
        pitch = _pitch_mm(tips)
    names = tip_names(len(tips), cfg.levels)
    identified = cfg.levels is not None and names[0] is not None if names else False
    if cfg.levels is not None and not identified:
        notes.append(
            f"found {len(tips)} spinous processes but the scan was planned over {len(cfg.levels)} levels "
            f"({cfg.levels[0]}–{cfg.levels[-1]}); levels are not named"
        )

    measured: list[VertebraTilt] = []
    tip_of: list[int] = []
    predicted = tips.xy_mm[:, 1].copy()
    if coronal is not None:
        arches = find_arches(bones, x_centre, cfg.vertebrae)
        sym = SymmetryTilt(bones, cfg.vertebrae)
        anchors = _anchors(arches, tips, pitch)
        for y, source, tip in anchors:
            x0 = float(np.interp(y, bones.y_mm, x_centre))
            measured.append(sym.measure(x0, y, float(line.tilt_at(y)), source))
            tip_of.append(tip)
        narrow = SymmetryTilt(bones, _narrow(cfg.vertebrae))
        keep = clean_tilts(
            measured,
            lambda m, expected: narrow.measure(m.x_mm, m.y_mm, expected, m.source),
            min_score=cfg.min_score,
            outlier_deg=cfg.outlier_deg,
        )
        # every arch found places the tips, whether its tilt is trusted or not: leaving out one that mirrors poorly
        # makes a gap the monotone assignment fills by shifting every arch above it onto its neighbour's tip
        arch_rows = [i for i, m in enumerate(measured) if m.source == "arch"]
        predicted = predicted_arch_y(tips, lamina.y_mm, lamina.z_mm, pitch)
        assigned = associate(np.array([measured[i].y_mm for i in arch_rows]), predicted, tips.xy_mm[:, 1], pitch)
        for i, k in zip(arch_rows, assigned, strict=True):
            tip_of[i] = int(k)
        _assign_leftovers(measured, tip_of, arch_rows, predicted, pitch)
        in_run = _in_consecutive_run(tip_of, arch_rows)
        vertebrae = tuple(
            MeasuredVertebra(
                measured[i].x_mm,
                measured[i].y_mm,
                measured[i].tilt_deg,
                measured[i].score,
                measured[i].source,
                tip_of[i],
                names[tip_of[i]] if tip_of[i] >= 0 else None,
                i in in_run,
            )
            for i in keep
        )
        if len(keep) < len(measured):
            notes.append(
                f"{len(measured) - len(keep)} of {len(measured)} vertebral tilts were not trusted (poor symmetry)"
            )
    else:
        vertebrae = ()
        notes.append("no coronal image: curves from the spinous-process line only, no Cobb estimate")

    if len(vertebrae) >= 2 and len(tips) >= 2:
        curves = _curves_from_vertebrae(vertebrae, tips, predicted, pitch, cfg)
    else:
        curves = _curves_from_line(line, cfg)
        if coronal is not None:
            notes.append(
                f"{len(vertebrae)} vertebral tilts and {len(tips)} spinous-process tips: too few, curves and SPA "
                "from the spinous-process line's own extremes, no Cobb estimate"
            )
    return CurvatureResult(tuple(curves), vertebrae, tips, line, identified, tuple(notes), tuple(names))


def _spinous_tilt(v: MeasuredVertebra, tips: Tips, predicted: np.ndarray, pitch: float) -> tuple[float, bool]:
    """(SP-line tilt at the vertebra's own tip [deg], whether that tip is known for sure).

    Sure: the vertebra is a tip, or its arch was matched with a tip whose shaft leads to it (within 0.35 pitch) or
    that continues a run of consecutive pairs.
    Otherwise the tip's position is interpolated: the y where a tip's predicted arch offset (smooth along the
    spine) would put its arch at this one, and the chord tilt is interpolated there. A wrong whole-level guess
    costs the SPA several degrees near a curve's end; this costs a fraction of that.
    """
    tip_y = tips.xy_mm[:, 1]
    if len(tips) < 2:
        raise CurvatureError("fewer than two spinous-process tips were found; the SPA needs the tips")
    if v.tip >= 0 and (v.source == "tip" or v.tip_in_run or abs(v.y_mm - predicted[v.tip]) <= 0.35 * pitch):
        return float(tips.tilt_deg[v.tip]), True
    offsets = predicted - tip_y
    ys = np.arange(tip_y.min(), tip_y.max() + 1e-9, 0.5)
    y_tip = ys[int(np.argmin(np.abs(ys + np.interp(ys, tip_y, offsets) - v.y_mm)))]
    return float(np.interp(y_tip, tip_y, tips.tilt_deg)), False


def _curves_from_vertebrae(
    vertebrae: Sequence[MeasuredVertebra],
    tips: Tips,
    predicted: np.ndarray,
    pitch: float,
    config: CurvatureConfig,
) -> list[MeasuredCurve]:
    tilts = np.array([v.tilt_deg for v in vertebrae])
    curves = []
    for span in find_curves(tilts, config.min_curve_deg):
        lower, upper = vertebrae[span.lower], vertebrae[span.upper]
        (t_up, sure_up), (t_low, sure_low) = (_spinous_tilt(v, tips, predicted, pitch) for v in (upper, lower))
        spa = t_up - t_low
        source = "tips" if sure_up and sure_low else "tips-interpolated"
        curves.append(
            MeasuredCurve(
                upper.y_mm, lower.y_mm, upper.level, lower.level, upper.tilt_deg - lower.tilt_deg, spa, source
            )
        )
    return sorted(curves, key=lambda c: -c.upper_mm)


def _curves_from_line(line: SpinousLine, config: CurvatureConfig) -> list[MeasuredCurve]:
    ok = line.support > 0.05
    y, tilt = line.y_mm[ok], line.tilt_deg[ok]
    curves = [
        MeasuredCurve(float(y[s.upper]), float(y[s.lower]), None, None, None, s.angle_deg, "line")
        for s in find_curves(tilt, config.min_curve_deg)
    ]
    return sorted(curves, key=lambda c: -c.upper_mm)
