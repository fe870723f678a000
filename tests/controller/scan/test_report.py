"""The one typed report: its checked-in JSON schema is the one generated from it, and reports written before the
sensing boundary (no region, no sensing) still load."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from controller.scan.report import SCHEMA_FILE, ScanReport, json_schema

MINIMAL = {
    "schema": "sonospine.report/1",
    "state": "done",
    "force": {"target_n": 9.0, "rms_error_n": 0.004, "max_abs_error_n": 0.07},
    "tracking": {"lateral_rms_mm": 0.7, "detection_rate": 0.9},
    "frames": 1376,
    "durations": {"sweep_s": 180.0, "total_s": 194.0},
    "sweep": {"start_y_mm": -15.0, "end_y_mm": 470.0, "speed_mm_s": 3.0},
    "curves": [{"upper_mm": 200.0, "lower_mm": 60.0, "levels": ["T5", "T12"], "convex": "right", "spa_deg": 23.4}],
}


def test_the_checked_in_schema_is_the_one_generated_from_the_model() -> None:
    assert json.loads(SCHEMA_FILE.read_text()) == json_schema(), "regenerate: python -m controller.scan.report"


def test_an_older_report_loads_and_round_trips() -> None:
    report = ScanReport.model_validate(MINIMAL)
    assert report.region is None and report.curves[0].level_text == "T5–T12"
    assert ScanReport.model_validate(report.to_json()) == report


def test_unknown_fields_and_nan_are_handled() -> None:
    with pytest.raises(ValidationError, match="colour"):
        ScanReport.model_validate({**MINIMAL, "colour": "red"})
    nan = {**MINIMAL, "force": {"target_n": 9.0, "rms_error_n": float("nan")}}
    assert ScanReport.model_validate(nan).force.rms_error_n is None  # JSON has no NaN


def test_a_partial_result_is_typed_and_its_share_bounded() -> None:
    partial = {"status": "partial", "reason": "stop pressed", "planned_mm": 500.0, "swept_mm": 250.0, "share": 0.5}
    report = ScanReport.model_validate({**MINIMAL, "state": "aborted", "completeness": partial})
    assert report.is_partial and ScanReport.model_validate(report.to_json()) == report
    assert not ScanReport.model_validate(MINIMAL).is_partial  # an older report: no completeness, not partial
    with pytest.raises(ValidationError, match="share"):
        ScanReport.model_validate({**MINIMAL, "completeness": {**partial, "share": 1.5}})
    with pytest.raises(ValidationError, match="status"):
        ScanReport.model_validate({**MINIMAL, "completeness": {**partial, "status": "half"}})
