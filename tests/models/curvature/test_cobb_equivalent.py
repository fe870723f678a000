"""The Cobb-equivalent: a prediction interval around the calibrated value, the category and its boundaries."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from models.curvature.cobb_equivalent import (
    CalibrationError,
    CobbCalibration,
    LinearModel,
    category,
    cobb_equivalent,
    shipped_calibration,
)


def _calibration(s2: float = 4.0) -> CobbCalibration:
    tilts = LinearModel(("cobb_estimate_deg", "spa_deg"), np.array([0.5, 0.8, 0.3]), np.eye(3) * 1e-4, s2, 200)
    spa = LinearModel(("spa_deg",), np.array([2.0, 1.3]), np.eye(2) * 1e-4, 2 * s2, 200)
    return CobbCalibration(tilts, spa, {"test": True})


def test_the_interval_is_the_prediction_interval_of_the_calibration() -> None:
    eq = cobb_equivalent(20.0, 30.0, _calibration())
    assert eq.model == "with_tilts" and eq.deg == pytest.approx(0.5 + 0.8 * 30 + 0.3 * 20)
    half = 1.9719 * np.sqrt(4.0 + np.array([1, 30, 20]) @ (np.eye(3) * 1e-4) @ np.array([1, 30, 20]))
    assert eq.ci95_deg == pytest.approx((eq.deg - half, eq.deg + half), abs=1e-3)
    assert eq.category == "moderate" and eq.categories_in_interval == ("moderate",)
    without = cobb_equivalent(20.0, None, _calibration())
    assert without.model == "spa_only" and without.deg == pytest.approx(28.0)
    assert without.ci95_deg[1] - without.ci95_deg[0] > eq.ci95_deg[1] - eq.ci95_deg[0]


def test_categories_follow_the_clinical_bands_and_an_interval_can_reach_two() -> None:
    assert [category(a) for a in (0.0, 9.99, 10.0, 24.9, 25.0, 45.0, 80.0)] == [
        "not scoliosis",
        "not scoliosis",
        "mild",
        "mild",
        "moderate",
        "severe",
        "severe",
    ]
    near = cobb_equivalent(3.0, 24.0, _calibration(s2=9.0))
    assert set(near.categories_in_interval) == {"mild", "moderate"}


def test_the_shipped_calibration_loads_and_a_broken_file_is_refused(tmp_path: Path) -> None:
    shipped = shipped_calibration()
    assert shipped.with_tilts.dof >= 1 and shipped.provenance["command"].startswith("sonospine eval calibrate")
    doc = shipped.to_json()
    doc["with_tilts"]["coefficients"] = [1.0]
    with pytest.raises(CalibrationError, match="with_tilts"):
        CobbCalibration.from_json(json.loads(json.dumps(doc)))
    with pytest.raises(CalibrationError, match="schema"):
        CobbCalibration.from_json({"schema": "other"})
