"""Bad input is refused before the robot moves, with a message that names the field and the limit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan, ScanPlanError, force_for_bmi


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"target_force_n": 35.0}, r"target_force_n=35.0 N is outside the allowed range 2.0–20.0 N"),
        ({"target_force_n": -1.0}, r"target_force_n=-1.0 N"),
        ({"speed_mm_s": 25.0}, r"speed_mm_s=25.0 is not allowed.*10.0\] mm/s"),
        ({"imaging": "gpu"}, r"imaging='gpu' is not known; allowed: process, inline"),
        ({"start_y_mm": 100.0, "end_y_mm": 50.0}, r"end_y_mm=50.0 must be cranial"),
    ],
)
def test_plan_fields_out_of_range_are_refused(phantom_dir: Path, fields: dict[str, object], message: str) -> None:
    with pytest.raises(ScanPlanError, match=message):
        ScanPlan(**{"phantom_dir": phantom_dir, "target_force_n": 9.0, **fields})  # type: ignore[arg-type]


def test_missing_phantom_and_gains_files_are_named(tmp_path: Path, phantom_dir: Path) -> None:
    with pytest.raises(ScanPlanError, match=r"phantom_dir=.*is not a folder"):
        ScanPlan(phantom_dir=tmp_path / "nowhere", target_force_n=9.0)
    with pytest.raises(ScanPlanError, match=r"gains_file=.*does not exist"):
        ScanPlan(phantom_dir=phantom_dir, target_force_n=9.0, gains_file=tmp_path / "gains.json")


def test_a_folder_that_is_not_a_phantom_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScanPlanError, match="phantom_dir="):
        ScanJob(ScanPlan(phantom_dir=tmp_path, target_force_n=9.0))


def test_gains_of_another_schema_version_are_refused(tmp_path: Path, phantom_dir: Path) -> None:
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"schema": "sonospine.gains/0"}))
    with pytest.raises(ScanPlanError, match=r"sonospine\.gains/1"):
        ScanJob(ScanPlan(phantom_dir=phantom_dir, target_force_n=9.0, gains_file=gains))


def test_sweep_beyond_the_phantom_is_refused(phantom_dir: Path) -> None:
    with pytest.raises(ScanPlanError, match="leaves the phantom's skin"):
        ScanJob(ScanPlan(phantom_dir=phantom_dir, target_force_n=9.0, end_y_mm=900.0))


def test_force_presets_by_bmi() -> None:
    assert [force_for_bmi(b) for b in (17.0, 21.0, 27.0, 33.0)] == [7.0, 9.0, 11.0, 13.0]
    with pytest.raises(ScanPlanError, match="bmi=80"):
        force_for_bmi(80.0)
