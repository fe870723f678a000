"""A scan or teach session on a robot kind the control jobs do not drive end to end is refused at the request.

Until the scan job drives an xArm, a scan started on one would otherwise run on the simulation and be recorded as
done with simulated angles: a plausible result that never happened."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import Actor


@pytest.fixture
def worker_options() -> dict[str, Any]:
    return {"scan_job": "scan"}  # the real scan job, not the test job


def _xarm(client: TestClient, admin: dict[str, str]) -> int:
    robot = client.post("/api/v1/robots", json={"name": "bay-2", "kind": "xarm", "address": "10.0.0.5"}, headers=admin)
    assert robot.status_code == 201, robot.text
    return int(robot.json()["id"])


def test_a_scan_on_an_xarm_is_refused_and_never_ends_done_from_a_simulation(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor], admin: dict[str, str]
) -> None:
    clinician = actors[Role.clinician].headers
    xarm = _xarm(client, admin)
    body = {"patient_id": seeded["patient"], "robot_id": xarm, "preset_id": seeded["preset"]}
    refused = client.post("/api/v1/scans", json=body, headers=clinician)
    assert refused.status_code == 409, refused.text
    assert "not yet driven end to end" in refused.json()["detail"] and "'bay-2'" in refused.json()["detail"]
    scans = client.get("/api/v1/scans", params={"robot_id": xarm}, headers=clinician)
    assert scans.status_code == 200 and scans.json()["total"] == 0, "nothing was recorded for the xArm"


def test_a_teach_session_on_an_xarm_is_refused(
    client: TestClient, actors: dict[Role, Actor], admin: dict[str, str]
) -> None:
    technician = actors[Role.technician].headers
    xarm = _xarm(client, admin)
    refused = client.post(
        "/api/v1/demonstrations/sessions",
        json={"robot_id": xarm, "subject_kind": "phantom", "phantom_name": "x"},
        headers=technician,
    )
    assert refused.status_code == 409, refused.text
    assert "teach sessions are not yet driven end to end" in refused.json()["detail"]
