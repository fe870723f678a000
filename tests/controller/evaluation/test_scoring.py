"""Scoring a population scan against the reference standard, and rescoring a kept result without scanning."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from controller.evaluation.rescore import T_scan_patient_from_report, rescore_result
from controller.evaluation.scoring import match_curves
from controller.world.config import PATIENT_ORIGIN_WORLD_M

FIXTURE = Path(__file__).parent / "fixtures" / "pop2026-0001-single"  # population seed 2026, phantom 1, as scanned


def _load(name: str) -> dict:
    return json.loads((FIXTURE / name).read_text())


def test_the_compensatory_curves_a_scan_measures_are_matched_not_extra() -> None:
    # the scan measured T1-T9 30.9 deg, T9-L2 56.5 deg and L2-L5 25.3 deg; the spec lists only T9-L3 (63.7 deg),
    # and scored against it the other two were 'extra'. The true spine has them: T1-T9 and L3-L5, 31.8 deg each.
    report = _load("report.json")
    T = T_scan_patient_from_report(report, PATIENT_ORIGIN_WORLD_M)
    matches, extra = match_curves(_load("truth.json"), report, T)
    assert extra == []
    assert [(m.upper, m.lower, m.listed) for m in matches] == [
        ("T1", "T9", False),
        ("T9", "L3", True),
        ("L3", "L5", False),
    ]
    measured = [m.measured for m in matches]
    assert all(m is not None for m in measured)
    assert [m["levels"] for m in measured if m is not None] == [["T1", "T9"], ["T9", "L2"], ["L2", "L5"]]
    assert matches[0].measured_value("cobb_estimate_deg") == pytest.approx(30.9)
    assert matches[0].true_cobb_deg == pytest.approx(31.835, abs=1e-3)


def test_a_rescore_rebuilds_the_truth_and_scores_as_the_scan_does(tmp_path: Path) -> None:
    folder = tmp_path / "pop2026-0001-single"
    folder.mkdir()
    for name in ("result.json", "report.json", "curvature.json"):
        shutil.copy(FIXTURE / name, folder / name)
    kept = _load("result.json")
    rescored = rescore_result(folder)
    assert rescored["levels"] == kept["levels"]  # the same truth in the same scan frame: the levels score the same
    assert len(kept["extra_curves"]) == 2 and rescored["extra_curves"] == []  # scored against the listed curve only
    assert [c["listed"] for c in rescored["curves"]] == [False, True, False]
    assert rescored["listed_curves"] == [
        {"upper": "T9", "lower": "L3", "cobb_deg": pytest.approx(-63.67, abs=1e-3), "spa_deg": pytest.approx(-45.823)}
    ]
    assert {k: v for k, v in rescored.items() if k not in ("curves", "extra_curves", "listed_curves")} == {
        k: v for k, v in kept.items() if k not in ("curves", "extra_curves")
    }
