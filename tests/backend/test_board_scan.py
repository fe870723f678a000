"""A scan through the API that runs the paper's board experiment in a real worker process (PyBullet, QP)."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, wait_for_state

pytestmark = pytest.mark.sqlite_only  # the worker's job is what is tested; the database part is elsewhere


@pytest.fixture
def worker_options() -> dict[str, Any]:
    return {"scan_job": "board", "job_params": {"duration_s": 1.0}}


def test_board_experiment_scan_reports_its_metrics(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers, target_force_n=12.0)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
    scan = wait_for_state(client, scan_id, headers, ("done", "aborted"), timeout_s=120)
    assert scan["state"] == "done", scan["abort_reason"]
    report = scan["report"]
    assert report["completed"] is True, report["stop_reason"]
    assert report["reference"] == "step" and report["qp_failures"] == 0
    assert report["force_error_contact_max_n"] < 0.05  # the scan's 12 N were tracked (the paper's bound is 0.01)
    assert [e["state"] for e in scan["events"] if e["kind"] == "state"][1:4] == ["settle", "slide", "done"]
    telemetry = client.get(f"/api/v1/scans/{scan_id}/artifacts/telemetry.csv", headers=headers).text.splitlines()
    assert telemetry[0].startswith("time_s,state,force_n,target_force_n,px_m")
    assert len(telemetry) > 100


def test_a_force_above_the_scan_range_is_refused_before_any_worker_starts(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    """The API and the job read one force range (controller.limits): what the job would refuse after the arm
    moved is refused by the API, and nothing is created."""
    headers = actors[Role.clinician].headers
    body = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]}
    response = client.post("/api/v1/scans", json={**body, "target_force_n": 28.0}, headers=headers)
    assert response.status_code == 422 and "target_force_n" in response.json()["detail"], response.text
    assert "28" in response.json()["detail"] and "20" in response.json()["detail"]
    assert client.get("/api/v1/scans", headers=headers).json()["total"] == 0
