"""``sonospine calibrate``: bad records and settings are refused before the simulated world is built."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from controller.sensing.calibration import ProbeCalibration


def _record(tmp_path: Path, **fields: object) -> Path:
    path = tmp_path / "start.json"
    path.write_text(json.dumps({**ProbeCalibration("sim", "sim-linear-7.5MHz").to_json(), **fields}))
    return path


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"robot": "xarm-7"}, "belongs to robot 'xarm-7', not 'sim'"),
        ({"lag_s": 0.6}, "lag_s=0.6 s is outside 0–0.5 s"),
        ({"kind": "camera"}, "camera calibration"),
    ],
)
def test_a_wrong_starting_record_is_refused(tmp_path: Path, fields: dict[str, object], message: str) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["calibrate", "probe", "--calibration", str(_record(tmp_path, **fields)), "--out", str(out)]
    )
    assert result.exit_code == 2
    assert message in result.output
    assert not out.exists()  # refused before the phantom, the world or the arm


def test_a_wiggle_too_short_is_refused(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["calibrate", "probe", "--duration", "2", "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "duration_s=2.0 is outside 4–60 s" in result.output
    assert not (tmp_path / "out").exists()


def test_the_record_names_the_robot_given(tmp_path: Path) -> None:
    """The console's robot (``--robot sim-1``) refuses the simulated arm's default record (robot ``sim``)."""
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["calibrate", "probe", "--robot", "sim-1", "--calibration", str(_record(tmp_path)), "--out", str(out)]
    )
    assert result.exit_code == 2
    assert "belongs to robot 'sim', not 'sim-1'" in result.output
    assert not out.exists()
