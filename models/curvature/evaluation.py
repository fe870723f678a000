"""Accuracy of the curvature measurement against a phantom's ground truth, and the evaluation set.

``EVALUATION_SET`` covers single and double curves with Cobb 10°–45° and tissue depth 10–35 mm (plus a tall spine
with a deeper lordosis and a stiffer kyphosis); the tests and ``sonospine bench curvature`` both use it. None of
these specs can coincide with the detector's training phantoms (those are drawn at random from their own seed
stream).

A true curve is matched with the measured curve whose end vertebrae are the same levels when levels were
identified, else with the measured curve overlapping it most along y (the true curve's extent is taken between
its end vertebrae's posterior arches).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from models.curvature.measure import CurvatureResult, MeasuredCurve
from models.phantom import Phantom, PhantomSpec, parse_spec


def _spec(name: str, curves: list[dict[str, Any]], depth_mm: float, bmi: float, seed: int, **extra: Any) -> PhantomSpec:
    return parse_spec(
        {
            "schema": "sonospine.phantom/1",
            "name": name,
            "levels": {"from": "T1", "to": "L5"},
            "curves": curves,
            "tissue_depth_mm": depth_mm,
            "bmi": bmi,
            "seed": seed,
            **extra,
        }
    )


EVALUATION_SET: tuple[PhantomSpec, ...] = (
    _spec("eval-right-thoracic-30-d20", [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}], 20.0, 21.0, 100),
    _spec("eval-left-thoracic-45-d35", [{"upper": "T4", "lower": "T12", "cobb_deg": -45.0}], 35.0, 30.0, 101),
    _spec("eval-left-lumbar-20-d25", [{"upper": "T11", "lower": "L4", "cobb_deg": -20.0}], 25.0, 24.0, 102),
    _spec("eval-right-thoracic-10-d10", [{"upper": "T6", "lower": "T11", "cobb_deg": 10.0}], 10.0, 18.0, 103),
    _spec(
        "eval-double-40-35-d15",
        [{"upper": "T4", "lower": "T11", "cobb_deg": 40.0}, {"upper": "T11", "lower": "L4", "cobb_deg": -35.0}],
        15.0,
        19.0,
        104,
    ),
    _spec(
        "eval-double-25-20-d30",
        [{"upper": "T5", "lower": "T12", "cobb_deg": -25.0}, {"upper": "T12", "lower": "L4", "cobb_deg": 20.0}],
        30.0,
        27.0,
        105,
    ),
    _spec(
        "eval-right-thoracolumbar-15-d12",
        [{"upper": "T8", "lower": "L3", "cobb_deg": 15.0}],
        12.0,
        20.0,
        106,
        kyphosis_deg=40.0,
    ),
    _spec(
        "eval-right-35-d28-tall",
        [{"upper": "T6", "lower": "L1", "cobb_deg": 35.0}],
        28.0,
        25.0,
        107,
        vertebra_scale=1.15,
        lordosis_deg=45.0,
    ),
)


@dataclass(frozen=True)
class CurveError:
    """One true curve against its measured match (signed angles, + = convex right; errors measured − true)."""

    phantom: str
    upper: str
    lower: str
    cobb_true_deg: float
    spa_true_deg: float
    measured: MeasuredCurve | None

    @property
    def cobb_error_deg(self) -> float:
        if self.measured is None or self.measured.cobb_deg is None:
            return float("nan")
        return self.measured.cobb_deg - self.cobb_true_deg

    @property
    def spa_error_deg(self) -> float:
        return float("nan") if self.measured is None else self.measured.spa_deg - self.spa_true_deg

    def to_json(self) -> dict[str, Any]:
        m = self.measured
        return {
            "phantom": self.phantom,
            "true": {
                "levels": [self.upper, self.lower],
                "cobb_deg": round(self.cobb_true_deg, 2),
                "spa_deg": round(self.spa_true_deg, 2),
            },
            "measured": None
            if m is None
            else {
                "levels": m.levels,
                "cobb_deg": None if m.cobb_deg is None else round(m.cobb_deg, 2),
                "spa_deg": round(m.spa_deg, 2),
                "spa_source": m.spa_source,
            },
            "cobb_error_deg": round(self.cobb_error_deg, 2),
            "spa_error_deg": round(self.spa_error_deg, 2),
        }


def _arch_y_mm(phantom: Phantom, level: str) -> float:
    v = phantom.vertebra(level)
    return float(np.mean([p.centre_mm[1] for p in v.parts if p.part == "lamina"]))


def curve_errors(phantom: Phantom, result: CurvatureResult) -> list[CurveError]:
    """Match every true curve of ``phantom`` with a measured one (see the module docstring)."""
    errors = []
    for true in phantom.truth.curves:
        match: MeasuredCurve | None = None
        named = [c for c in result.curves if c.levels == [true.upper, true.lower]]
        if named:
            match = named[0]
        else:
            top, bottom = _arch_y_mm(phantom, true.upper), _arch_y_mm(phantom, true.lower)
            overlaps = [(min(top, c.upper_mm) - max(bottom, c.lower_mm), i) for i, c in enumerate(result.curves)]
            best = max(overlaps, default=(0.0, -1))
            match = result.curves[best[1]] if best[0] > 0 else None
        errors.append(CurveError(phantom.spec.name, true.upper, true.lower, true.cobb_deg, true.spa_deg, match))
    return errors


@dataclass(frozen=True)
class Summary:
    curves: int
    matched: int
    spa_mean_abs_deg: float
    spa_max_abs_deg: float
    cobb_mean_abs_deg: float
    cobb_max_abs_deg: float

    def to_json(self) -> dict[str, Any]:
        return {k: (round(v, 2) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def summarise(errors: list[CurveError]) -> Summary:
    """Mean and max absolute errors over the curves (an unmatched curve counts as a failure: infinite error)."""
    spa = np.array([abs(e.spa_error_deg) if e.measured else np.inf for e in errors])
    cobb = np.array([abs(e.cobb_error_deg) if e.measured else np.inf for e in errors])
    return Summary(
        curves=len(errors),
        matched=sum(e.measured is not None for e in errors),
        spa_mean_abs_deg=float(np.mean(spa)),
        spa_max_abs_deg=float(np.max(spa)),
        cobb_mean_abs_deg=float(np.mean(cobb)),
        cobb_max_abs_deg=float(np.max(cobb)),
    )
