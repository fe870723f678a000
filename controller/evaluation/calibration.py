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
