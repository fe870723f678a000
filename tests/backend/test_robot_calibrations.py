"""A robot's calibrations: each submission is a new version made current, a refused one changes nothing, and the
worker is given the stored document unchanged (it reads back the same calibration)."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role, User
from backend.services import calibrations, scans
from controller.sensing.calibration import CameraCalibration, ProbeCalibration, camera_calibration
from controller.worker.rig import RobotRecord
from tests.backend.conftest import Actor
from tests.backend.helpers import add_running_scan, create_scan

ROBOTS = "/api/v1/robots"


def probe_document(robot: str = "sim-1", **fields: Any) -> dict[str, Any]:
    values = {"lag_s": 0.08, "spacing_lateral_mm": 0.127, "method": "wiggle over L4", **fields}
    return ProbeCalibration(robot, "L12-5", **values).to_json()


def _history(client: TestClient, robot_id: int, headers: dict[str, str]) -> dict[str, Any]:
    response = client.get(f"{ROBOTS}/{robot_id}/calibrations", headers=headers)
    assert response.status_code == 200, response.text
    return dict(response.json())


def _submit(client: TestClient, robot_id: int, document: dict[str, Any], headers: dict[str, str]) -> Any:
    return client.post(f"{ROBOTS}/{robot_id}/calibrations", json=document, headers=headers)


def test_each_submission_is_the_next_version_and_the_robot_carries_the_newest(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    robot_id, technician = seeded["robot"], actors[Role.technician].headers
    first = _submit(client, robot_id, probe_document(), technician)
    assert first.status_code == 201, first.text
    assert first.json()["version"] == 1 and first.json()["summary"]["lag_ms"] == 80.0
    second = _submit(client, robot_id, probe_document(lag_s=0.095, version=7), technician)
    assert second.status_code == 201, second.text
    assert second.json()["version"] == 2, "the version is the record's count, not the file's"

    history = _history(client, robot_id, technician)
    assert history["total"] == 2 and [c["version"] for c in history["items"]] == [2, 1]
    assert history["items"][1]["document"]["lag_s"] == 0.08, "the older version is kept as it was"
    assert history["items"][0]["created_by"] == first.json()["created_by"]

    robot = client.get(f"{ROBOTS}/{robot_id}", headers=technician).json()
    assert robot["calibration"]["probe"] == second.json()["document"]
    current = robot["calibrations"]["probe"]
    assert (current["version"], current["lag_ms"], current["spacing_lateral_mm"]) == (2, 95.0, 0.127)
    assert robot["calibrations"]["camera"] is None


def test_a_camera_calibration_is_kept_beside_the_probe_one(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    T = np.eye(4)
    T[:3, 3] = [0.4, -0.1, 0.9]
    camera = camera_calibration("sim-1", "d435", T, method="six fiducials", residual_mm=0.42).to_json()
    assert _submit(client, seeded["robot"], probe_document(), admin).status_code == 201
    response = _submit(client, seeded["robot"], camera, admin)
    assert response.status_code == 201, response.text
    assert response.json()["summary"]["residual_mm"] == 0.42
    robot = client.get(f"{ROBOTS}/{seeded['robot']}", headers=admin).json()
    assert robot["calibrations"]["camera"]["translation_m"] == [0.4, -0.1, 0.9]
    assert robot["calibrations"]["camera"]["version"] == 1 and robot["calibrations"]["probe"]["version"] == 1
    only_camera = client.get(f"{ROBOTS}/{seeded['robot']}/calibrations", params={"kind": "camera"}, headers=admin)
    assert [c["kind"] for c in only_camera.json()["items"]] == ["camera"]


def test_the_scans_worker_params_carry_the_current_calibration_and_read_it_back_unchanged(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    submitted = probe_document(lag_s=0.12, spacing_axial_mm=0.131)
    _submit(client, seeded["robot"], probe_document(), actors[Role.technician].headers)
    stored = _submit(client, seeded["robot"], submitted, actors[Role.technician].headers).json()["document"]
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    with state.sessions() as db:
        clinician = db.get(User, actors[Role.clinician].user_id)
        assert clinician is not None
        plan = scans.begin(db, scan_id, clinician, ceiling_n=state.settings.force_ceiling_n)
    robot_params = json.loads(json.dumps(plan.params["robot"]))  # as the worker receives it
    assert robot_params["calibration"]["probe"] == stored
    calibration = RobotRecord.from_params(robot_params).probe_calibration()
    expected = ProbeCalibration(**{k: v for k, v in submitted.items() if k not in ("schema", "kind")})
    assert calibration == ProbeCalibration(**{**expected.__dict__, "version": 2})


def test_a_refused_document_changes_nothing(client: TestClient, seeded: dict[str, int], admin: dict[str, str]) -> None:
    robot_id = seeded["robot"]
    assert _submit(client, robot_id, probe_document(), admin).status_code == 201
    before = client.get(f"{ROBOTS}/{robot_id}", headers=admin).json()
    too_late = {**probe_document(), "lag_s": 0.8}
    wrong_schema = {**probe_document(), "schema": "sonospine.calibration/0"}
    refused = {
        "belongs to robot 'bay-2', not 'sim-1'": probe_document(robot="bay-2"),
        "lag_s=0.8 s is outside 0–0.5 s": too_late,
        "spacing_lateral_mm=3.0 mm is outside 0.01–2.0 mm": {**probe_document(), "spacing_lateral_mm": 3.0},
        "expected 'sonospine.calibration/1'": wrong_schema,
        "kind 'imu' is not known; allowed: probe, camera": {**probe_document(), "kind": "imu"},
        "lag_s='0.08': input should be a valid number": {**probe_document(), "lag_s": "0.08"},
        "method is 600 characters long; at most 500": {**probe_document(), "method": "m" * 600},
        "created_at='yesterday' is not an ISO 8601 time": {**probe_document(), "created_at": "yesterday"},
        "residual_mm=-1.0; a fit's RMS is finite and >= 0": camera_calibration(
            "sim-1", "d435", np.eye(4), residual_mm=-1.0
        ).to_json(),
        "T_robot_camera.0.1='0': input should be a valid number": {
            **camera_calibration("sim-1", "d435", np.eye(4), residual_mm=0.5).to_json(),
            "T_robot_camera": [[1, "0", 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        },
    }
    for says, document in refused.items():
        response = _submit(client, robot_id, document, admin)
        assert response.status_code == 422, (says, response.text)
        assert response.json()["code"] == "calibration_refused" and says in response.json()["detail"], response.text
    assert _history(client, robot_id, admin)["total"] == 1
    assert client.get(f"{ROBOTS}/{robot_id}", headers=admin).json()["calibration"] == before["calibration"]


def test_only_who_may_edit_robots_submits_and_never_while_it_scans(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    robot_id = seeded["robot"]
    for role in (Role.clinician, Role.integration):
        assert _submit(client, robot_id, probe_document(), actors[role].headers).status_code == 403
    assert _history(client, robot_id, actors[Role.clinician].headers)["total"] == 0, "readers may read it"
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.admin].user_id)
    busy = _submit(client, robot_id, probe_document(), actors[Role.admin].headers)
    assert busy.status_code == 409 and f"running scan {scan_id}" in busy.json()["detail"]
    assert _history(client, robot_id, actors[Role.admin].headers)["total"] == 0


def test_each_submission_is_audited(client: TestClient, seeded: dict[str, int], admin: dict[str, str]) -> None:
    _submit(client, seeded["robot"], probe_document(), admin)
    query = {"resource": "robot", "action": "calibrate"}
    entries = client.get("/api/v1/audit", params=query, headers=admin).json()["items"]
    assert len(entries) == 1 and entries[0]["detail"]["version"] == 1 and entries[0]["detail"]["kind"] == "probe"
    assert entries[0]["resource_id"] == str(seeded["robot"])


def test_the_robot_record_round_trips_but_its_documents_change_only_by_submission(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    robot_id = seeded["robot"]
    _submit(client, robot_id, probe_document(), admin)
    record = client.get(f"{ROBOTS}/{robot_id}", headers=admin).json()["calibration"]
    same = client.patch(f"{ROBOTS}/{robot_id}", json={"calibration": {**record, "probe_mass_kg": 0.3}}, headers=admin)
    assert same.status_code == 200, same.text
    assert same.json()["calibration"]["probe"] == record["probe"] and same.json()["calibration"]["probe_mass_kg"] == 0.3
    left_out = client.patch(f"{ROBOTS}/{robot_id}", json={"calibration": {"notes": "new mount"}}, headers=admin)
    assert left_out.json()["calibration"]["probe"] == record["probe"], "an update leaves the documents as they are"

    changed = {**record, "probe": {**record["probe"], "lag_s": 0.3}}
    refused = client.patch(f"{ROBOTS}/{robot_id}", json={"calibration": changed}, headers=admin)
    assert refused.status_code == 422 and "calibrations" in refused.json()["detail"]
    renamed = client.patch(f"{ROBOTS}/{robot_id}", json={"name": "sim-2"}, headers=admin)
    assert renamed.status_code == 422 and "keep the name" in renamed.json()["detail"]
    created = client.post(
        ROBOTS, json={"name": "sim-3", "kind": "sim", "calibration": {"probe": probe_document("sim-3")}}, headers=admin
    )
    assert created.status_code == 422 and "create the robot first" in created.json()["detail"]
    assert client.get(f"{ROBOTS}/{robot_id}", headers=admin).json()["calibration"]["probe"] == record["probe"]


def _read_back(calibration: ProbeCalibration | CameraCalibration, version: int) -> object:
    """The calibration the worker builds from ``calibration`` stored as ``version`` and sent as JSON."""
    stored = json.loads(json.dumps(calibrations.stored_document(calibration, version), allow_nan=False))
    record = RobotRecord.from_params({"kind": "sim", "name": "sim-1", "calibration": {stored["kind"]: stored}})
    return record.probe_calibration() if stored["kind"] == "probe" else record.camera_calibration()


def test_the_worker_reads_back_the_stored_document_as_the_calibration_that_was_checked() -> None:
    T = np.eye(4)
    T[:3, 3] = [0.35, 0.0, 0.8]
    probe = ProbeCalibration("sim-1", "L12-5", lag_s=0.061, origin_col=300.25, lateral_sign=-1)
    measured = camera_calibration("sim-1", "d435", T, residual_mm=0.7)
    assert _read_back(probe, 3) == dataclasses.replace(probe, version=3)
    assert _read_back(measured, 3) == dataclasses.replace(measured, version=3)

    nominal = _read_back(camera_calibration("sim-1", "d435", T), 2)  # residual NaN: stored without it
    assert isinstance(nominal, CameraCalibration) and math.isnan(nominal.residual_mm)
    assert nominal.version == 2 and np.array_equal(nominal.matrix, T)
