"""`sonospine eval scans` scores its reports against the same reference standard as the population."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.evaluation.score import compare_curves
from controller.evaluation.scoring import match_curves
from controller.scan.report import ScanReport
from controller.world.config import PATIENT_ORIGIN_WORLD_M
from models.phantom import build_phantom, parse_spec

FIXTURE = Path(__file__).parent / "fixtures" / "pop2026-0001-single"


def test_eval_scans_and_the_population_score_a_report_alike() -> None:
    report_json = json.loads((FIXTURE / "report.json").read_text())
    spec = json.loads((FIXTURE / "result.json").read_text())["spec"]
    truth = build_phantom(parse_spec(spec)).truth
    T_world_patient = np.eye(4)
    T_world_patient[:3, 3] = PATIENT_ORIGIN_WORLD_M
    comparison = compare_curves(truth, ScanReport.model_validate(report_json), T_world_patient)
    T_scan_patient = np.linalg.inv(np.asarray(report_json["region"]["T_world_scan"])) @ T_world_patient
    matches, extra = match_curves(truth.to_json(), report_json, T_scan_patient)
    assert comparison.extra == [] and extra == []
    assert [(c.upper, c.lower, c.listed) for c in comparison.curves] == [(m.upper, m.lower, m.listed) for m in matches]
    for c, m in zip(comparison.curves, matches, strict=True):
        assert c.true_cobb_deg == pytest.approx(m.true_cobb_deg)
        assert c.measured_cobb_deg == pytest.approx(m.measured_value("cobb_estimate_deg"))
        assert c.measured_spa_deg == pytest.approx(m.measured_value("spa_deg"))
