"""Fitting the Cobb-equivalent calibration (:mod:`models.curvature.cobb_equivalent`) on population results.

Ordinary least squares (``statsmodels``) of the true Cobb angle on the measured Cobb estimate and SPA of every
found curve (and, for curves without vertebral tilts, on the SPA alone). The calibration should be fitted on one
population seed and judged on another: the population table's interval coverage is then an honest figure.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from typing import Any

import numpy as np

from controller.evaluation.errors import EvaluationError
from models.curvature.cobb_equivalent import CobbCalibration, LinearModel

MIN_CURVES = 8


def _ols(x: np.ndarray, y: np.ndarray, inputs: tuple[str, ...]) -> LinearModel:
    import statsmodels.api as sm

    fit = sm.OLS(y, sm.add_constant(x, has_constant="add")).fit()
    return LinearModel(
        inputs=inputs,
        coefficients=np.asarray(fit.params, dtype=float),
        covariance=np.asarray(fit.cov_params(), dtype=float),
        residual_variance=float(fit.scale),
        dof=round(fit.df_resid),
    )


def fit_calibration(results: Sequence[dict[str, Any]], provenance: dict[str, Any]) -> CobbCalibration:
    """Calibrate on the found curves of population results (``sonospine.population-result/1`` documents)."""
    rows = [
        (c["measured_cobb_deg"], c["measured_spa_deg"], c["true_cobb_deg"])
        for r in results
        for c in r["curves"]
        if c.get("measured_spa_deg") is not None
    ]
    with_tilts = np.array([row for row in rows if row[0] is not None], dtype=float)
    spa = np.array([(row[1], row[2]) for row in rows], dtype=float)
    if len(with_tilts) < MIN_CURVES:
        raise EvaluationError(
            f"{len(with_tilts)} found curves with a Cobb estimate; calibrating needs at least {MIN_CURVES}"
        )
    return CobbCalibration(
        with_tilts=_ols(with_tilts[:, :2], with_tilts[:, 2], ("cobb_estimate_deg", "spa_deg")),
        spa_only=_ols(spa[:, :1], spa[:, 1], ("spa_deg",)),
        provenance={
            **provenance,
            "curves": len(with_tilts),
            "phantoms": len(results),
            "fitted_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        },
    )


def open_loop_result(member: Any, step_mm: float = 0.6, render_scale: float = 0.5) -> dict[str, Any]:
    """One population phantom measured on a simulated sweep without the robot (the probe follows the true spinous
    line; detections = truth with detector-like errors, :class:`models.reconstruction.simulate.DetectionNoise`),
    scored like a closed-loop scan: a cheap source of (measured, true) pairs for the calibration."""
    from controller.evaluation.scoring import match_curves
    from models.curvature.measure import measure_curvature
    from models.curvature.report import curve_fields
    from models.phantom import build_phantom, parse_spec
    from models.reconstruction.pipeline import reconstruct_frames
    from models.reconstruction.simulate import DetectionNoise, SweepConfig, simulate_sweep

    phantom = build_phantom(parse_spec(member.spec))
    batch = simulate_sweep(
        phantom,
        SweepConfig(step_mm=step_mm, render_scale=render_scale, margin_mm=10.0),
        noise=DetectionNoise(seed=int(member.spec["seed"]) % 2**31),
    )
    rec = reconstruct_frames(batch)
    curvature = measure_curvature(rec.tracking, rec.coronal)
    report = {"curves": [curve_fields(c, with_equivalent=False) for c in curvature.curves]}
    matches, extra = match_curves(phantom.truth.to_json(), report)  # simulated sweeps are in the phantom's frame
    return {
        "phantom": member.name,
        "pattern": member.pattern,
        "state": "done",
        "curves": [m.to_json() for m in matches],
        "extra_curves": extra,
    }
