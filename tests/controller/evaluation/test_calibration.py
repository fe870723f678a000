"""The Cobb-equivalent calibration: OLS recovers a known relation, and its 95 % intervals hold 95 % of new curves."""

from __future__ import annotations

import numpy as np
import pytest

from controller.evaluation.calibration import fit_calibration
from controller.evaluation.errors import EvaluationError
from models.curvature.cobb_equivalent import cobb_equivalent


def _results(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    true = rng.uniform(5, 70, n)
    tilts = true * 0.95 + rng.normal(0, 1.5, n)  # the tilt estimate reads a little low
    spa = 0.7 * true + rng.normal(0, 2.5, n)  # SPA runs smaller than Cobb
    return [
        {
            "phantom": f"p{i}",
            "state": "done",
            "curves": [{"measured_cobb_deg": float(t), "measured_spa_deg": float(s), "true_cobb_deg": float(c)}],
        }
        for i, (t, s, c) in enumerate(zip(tilts, spa, true, strict=True))
    ]


def test_the_fit_corrects_the_bias_and_its_intervals_cover_new_curves() -> None:
    calibration = fit_calibration(_results(300, 1), {"command": "sonospine eval calibrate (test)"})
    _, b1, b2 = calibration.with_tilts.coefficients
    assert b1 + 0.7 * b2 == pytest.approx(1.0, abs=0.05)  # combined slope undoes the under-reading
    held_out = _results(2000, 2)
    inside = []
    for r in held_out:
        c = r["curves"][0]
        eq = cobb_equivalent(c["measured_spa_deg"], c["measured_cobb_deg"], calibration)
        inside.append(eq.ci95_deg[0] <= c["true_cobb_deg"] <= eq.ci95_deg[1])
    assert 0.93 <= float(np.mean(inside)) <= 0.97


def test_too_few_curves_are_refused() -> None:
    with pytest.raises(EvaluationError, match="at least 8"):
        fit_calibration(_results(5, 3), {})
