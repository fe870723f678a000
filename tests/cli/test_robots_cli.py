"""``sonospine robots calibration add|list``: the file ``sonospine calibrate`` writes goes into the robot's record as
its next version, as the account named by ``--by``; another robot's file is refused and nothing is stored."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from backend.db.engine import make_engine, make_session_factory
from backend.db.tables import AuditEvent, Robot, RobotKind, Role, User
from cli.app import app
from controller.sensing.calibration import ProbeCalibration, camera_calibration
from controller.worker.rig import RobotRecord


@pytest.fixture
def database(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A migrated SQLite database with the robot ``bay-1``, a technician ``tech`` and a clinician ``doc``."""
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("SONOSPINE_DATABASE_URL", url)
    monkeypatch.setenv("SONOSPINE_DATA_DIR", str(tmp_path / "data"))
    assert CliRunner().invoke(app, ["db", "upgrade"]).exit_code == 0
    engine = make_engine(url)
    with make_session_factory(engine)() as db:
        db.add(Robot(name="bay-1", kind=RobotKind.sim, calibration={}))
        for name, role in (("tech", Role.technician), ("doc", Role.clinician)):
            db.add(User(username=name, full_name=name, role=role, password_hash="x"))
        db.commit()
    engine.dispose()
    return url


def _write(path: Path, document: dict[str, object]) -> Path:
    path.write_text(json.dumps(document, indent=2) + "\n")  # as cli/calibrate.py writes it (NaN included)
    return path


def _robot(url: str) -> dict[str, Any]:
    engine = make_engine(url)
    with make_session_factory(engine)() as db:
        robot = db.query(Robot).one()
        record = {
            "kind": robot.kind.value,
            "name": robot.name,
            "calibration": robot.calibration,
            "slicer_stream": robot.slicer_stream,
        }
    engine.dispose()
    return record


def test_add_stores_the_next_version_and_list_shows_the_history(database: str, tmp_path: Path) -> None:
    runner = CliRunner()
    probe = ProbeCalibration("bay-1", "L12-5", lag_s=0.07, method="wiggle over L4")
    first = runner.invoke(
        app,
        ["robots", "calibration", "add", "bay-1", str(_write(tmp_path / "p.json", probe.to_json())), "--by", "tech"],
    )
    assert first.exit_code == 0, first.output
    assert json.loads(first.output)["version"] == 1 and json.loads(first.output)["lag_ms"] == 70.0
    again = probe.with_values(lag_s=0.075)
    second = runner.invoke(
        app,
        ["robots", "calibration", "add", "bay-1", str(_write(tmp_path / "p2.json", again.to_json())), "--by", "tech"],
    )
    assert second.exit_code == 0 and json.loads(second.output)["version"] == 2, second.output

    camera = camera_calibration("bay-1", "d435", np.eye(4))  # nominal: residual_mm is NaN in the file
    added = runner.invoke(
        app,
        ["robots", "calibration", "add", "bay-1", str(_write(tmp_path / "c.json", camera.to_json())), "--by", "tech"],
    )
    assert added.exit_code == 0, added.output

    listed = runner.invoke(app, ["robots", "calibration", "list", "bay-1"])
    lines = [json.loads(line) for line in listed.output.splitlines()]
    assert [(line["kind"], line["version"]) for line in lines] == [("camera", 1), ("probe", 2), ("probe", 1)]
    assert {line["by"] for line in lines} == {"tech"}

    record = RobotRecord.from_params(json.loads(json.dumps(_robot(database))))
    assert record.probe_calibration() == ProbeCalibration(**{**again.__dict__, "version": 2})
    stored_camera = record.camera_calibration()
    assert stored_camera is not None and np.array_equal(stored_camera.matrix, np.eye(4))
    assert np.isnan(stored_camera.residual_mm), "not measured stays not measured"


def test_another_robots_file_or_a_reader_is_refused_and_nothing_is_stored(database: str, tmp_path: Path) -> None:
    runner = CliRunner()
    other = _write(tmp_path / "other.json", ProbeCalibration("bay-2", "L12-5").to_json())
    refused = runner.invoke(app, ["robots", "calibration", "add", "bay-1", str(other), "--by", "tech"])
    assert refused.exit_code == 1 and "belongs to robot 'bay-2', not 'bay-1'" in refused.output
    mine = _write(tmp_path / "mine.json", ProbeCalibration("bay-1", "L12-5").to_json())
    reader = runner.invoke(app, ["robots", "calibration", "add", "bay-1", str(mine), "--by", "doc"])
    assert reader.exit_code == 1 and "may not calibrate robots" in reader.output
    unknown = runner.invoke(app, ["robots", "calibration", "add", "bay-9", str(mine), "--by", "tech"])
    assert unknown.exit_code == 1 and "'bay-9' does not exist" in unknown.output
    assert _robot(database)["calibration"] == {}
    assert runner.invoke(app, ["robots", "calibration", "list", "bay-1"]).output == ""


def _slicer(*args: str) -> Any:
    return CliRunner().invoke(app, ["robots", "slicer", "bay-1", *args])


def test_slicer_switches_the_robots_stream_and_keeps_what_is_not_given(database: str) -> None:
    shown = _slicer()
    assert shown.exit_code == 0, shown.output
    assert json.loads(shown.output)["slicer_stream"]["enabled"] is False, "a robot never set is off"
    on = _slicer("--on", "--port", "18950", "--by", "tech")
    assert on.exit_code == 0, on.output
    assert json.loads(on.output)["slicer_stream"] == {
        "enabled": True,
        "allow_remote": False,
        "host": "127.0.0.1",
        "port": 18950,
        "image_device": "Image_Reference",
        "probe_device": "ProbeToReference",
        "state_device": "ScanState",
    }
    off = _slicer("--off", "--by", "tech")
    assert off.exit_code == 0 and json.loads(off.output)["slicer_stream"]["port"] == 18950, "the port stays"
    engine = make_engine(database)
    with make_session_factory(engine)() as db:
        stored = db.query(Robot).one().slicer_stream
        audited = [e.detail["slicer_stream"]["to"]["enabled"] for e in db.query(AuditEvent).order_by(AuditEvent.id)]
    engine.dispose()
    assert stored is not None and stored["enabled"] is False and stored["port"] == 18950
    assert audited == [True, False], "each change is audited as the account named by --by"


def test_slicer_refuses_a_bad_setting_a_reader_and_a_change_without_an_account(database: str) -> None:
    port = _slicer("--on", "--port", "80", "--by", "tech")
    assert port.exit_code == 1 and "slicer_stream.port: a TCP port 1024–65535" in port.output, port.output
    remote = _slicer("--on", "--host", "10.0.0.7", "--by", "tech")
    assert remote.exit_code == 1 and "slicer_stream.host" in remote.output and "allow_remote" in remote.output
    reader = _slicer("--on", "--by", "doc")
    assert reader.exit_code == 1 and "may not change robots" in reader.output
    nobody = _slicer("--on")
    assert nobody.exit_code == 2 and "--by" in nobody.output
    assert _robot(database)["slicer_stream"] is None, "nothing was changed"
    allowed = _slicer("--on", "--host", "0.0.0.0", "--allow-remote", "--by", "tech")
    assert allowed.exit_code == 0 and json.loads(allowed.output)["slicer_stream"]["host"] == "0.0.0.0"
