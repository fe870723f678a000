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


def test_a_force_the_board_job_refuses_aborts_with_its_reason(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers, target_force_n=28.0)  # within the console's 30 N ceiling
    client.post(f"/api/v1/scans/{scan_id}/start", headers=headers)
    scan = wait_for_state(client, scan_id, headers, ("done", "aborted"), timeout_s=120)
    assert scan["state"] == "aborted" and "above the configured ceiling of 25 N" in scan["abort_reason"]
