"""The reference standard: the Cobb rule on the true tilts, compensatory curves included, the spec's curves marked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.evaluation.reference import MeasuredSpan, ReferenceCurve, match_reference, reference_curves

FIXTURE = Path(__file__).parent / "fixtures" / "pop2026-0001-single"


def _truth(tilts_cranial_first: list[float], listed: list[dict[str, Any]]) -> dict[str, Any]:
    names = [f"T{i}" for i in range(1, 13)] + [f"L{i}" for i in range(1, 6)]
    return {
        "levels": [
            {
                "name": n,
                "sp_tip_mm": [0.0, 400.0 - 25.0 * k, 40.0],
                "upper_endplate_tilt_deg": t,
                "lower_endplate_tilt_deg": t,
            }
            for k, (n, t) in enumerate(zip(names, tilts_cranial_first, strict=True))
        ],
        "curves": listed,
    }


def test_a_thoracolumbar_curve_has_the_compensatory_curves_its_end_vertebrae_leave() -> None:
    # population seed 2026, phantom 1: the spec lists T9-L3 (-63.7 deg); the true spine also has T1-T9 and L3-L5
    truth = json.loads((FIXTURE / "truth.json").read_text())
    curves = reference_curves(truth)
    assert [(c.upper, c.lower, c.listed) for c in curves] == [
        ("T1", "T9", False),
        ("T9", "L3", True),
        ("L3", "L5", False),
    ]
    listed = truth["curves"][0]
    assert curves[1].cobb_deg == pytest.approx(listed["cobb_deg"], abs=1e-3)  # the same rule as truth.json's
    assert curves[1].spa_deg == pytest.approx(listed["spa_deg"], abs=1e-3)
    tilt = {lv["name"]: lv["upper_endplate_tilt_deg"] for lv in truth["levels"]}
    assert curves[0].cobb_deg == pytest.approx(tilt["T1"] - tilt["T9"]) and curves[0].cobb_deg > 25.0
    assert curves[2].cobb_deg == pytest.approx(tilt["L3"] - tilt["L5"]) and curves[2].cobb_deg > 25.0


def test_reversals_smaller_than_the_threshold_are_no_curve_and_a_straight_spine_has_none() -> None:
    assert reference_curves(_truth([0.0] * 17, [])) == []
    wiggle = [0.0, 1.0, 2.0, 1.0, 0.0, -1.0, -2.0, -1.0, 0.0, 1.0, 2.0, 1.0, 0.0, -1.0, -2.0, -1.0, 0.0]
    assert reference_curves(_truth(wiggle, [])) == []  # 4 deg swings: below the 5 deg threshold
    doubled = [2.0 * t for t in wiggle]  # 8 deg swings: four curves of 8 deg (and the 4 deg ones at the ends)
    assert [round(abs(c.cobb_deg)) for c in reference_curves(_truth(doubled, []))] == [8, 8, 8]
    assert reference_curves(_truth(doubled, []), min_curve_deg=9.0) == []


def test_a_curve_is_listed_only_when_the_spec_names_one_of_its_side_over_most_of_it() -> None:
    tilts = list(
        np.concatenate([np.linspace(0.0, 12.0, 4), np.linspace(12.0, -12.0, 8)[1:], np.linspace(-12.0, 0.0, 7)[1:]])
    )
    truth = _truth(tilts, [{"upper": "T4", "lower": "T11", "cobb_deg": 24.0}])
    curves = reference_curves(truth)
    assert [(c.upper, c.lower, c.listed) for c in curves] == [
        ("T1", "T4", False),
        ("T4", "T11", True),
        ("T11", "L5", False),
    ]
    wrong_side = _truth(tilts, [{"upper": "T4", "lower": "T11", "cobb_deg": -24.0}])
    assert not any(c.listed for c in reference_curves(wrong_side))


def test_the_largest_curve_chooses_its_measured_curve_first() -> None:
    reference = [ReferenceCurve("T1", "T4", -8.0, -6.0, False), ReferenceCurve("T4", "T11", 30.0, 25.0, True)]
    tip_y = {"T1": 400.0, "T4": 325.0, "T11": 150.0}
    # the right-convex measured curve also touches T1-T4's span; the left one lies on T1-T4
    measured = [MeasuredSpan("left", 400.0, 320.0), MeasuredSpan("right", 330.0, 150.0)]
    assert match_reference(reference, tip_y, measured) == {1: 1, 0: 0}
    # a left curve on the big curve's span goes to the left T1-T4 it touches; the right T4-T11 is missed
    assert match_reference(reference, tip_y, [MeasuredSpan("left", 330.0, 150.0)]) == {0: 0}
