"""The scan's timing-sensitive paths on a busy machine: stress-ng with twice as many CPU hogs as cores, and
threads reading the scan list as a busy console does, in the backend's own process (its GIL is contended too).

The outcomes asserted are the quiet machine's: a real worker running the paper's board experiment (PyBullet,
QP) ends ``done`` with no heartbeat lapse, no 500s, the robot not latched; a Stop is a controlled stop that ends
``done`` without latching."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, scan_state, wait_for, wait_for_state
from tests.load import cpu_load, request_flood

pytestmark = pytest.mark.sqlite_only  # the load is on the processes; the databases' races are tested elsewhere


@pytest.fixture
def worker_options() -> dict[str, Any]:
    return {"scan_job": "board", "job_params": {"duration_s": 4.0}}


def _reader(client: TestClient, headers: dict[str, str]) -> Any:
    return lambda: client.get("/api/v1/scans", headers=headers).status_code


def _robot(client: TestClient, robot_id: int, headers: dict[str, str]) -> dict[str, Any]:
    return client.get(f"/api/v1/robots/{robot_id}", headers=headers).json()  # type: ignore[no-any-return]


def test_a_board_scan_ends_done_on_a_busy_machine(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers, target_force_n=12.0)
    with cpu_load(), request_flood(_reader(client, headers)) as statuses:
        assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
        scan = wait_for_state(client, scan_id, headers, ("done", "aborted"), timeout_s=300)
    assert scan["state"] == "done", scan["abort_reason"]
    assert scan["report"]["completed"] is True and scan["report"]["qp_failures"] == 0
    assert not [e for e in scan["events"] if e["kind"] == "safety"], "a safety notice under load"
    assert set(statuses) == {200} and statuses[200] > 20, statuses
    robot = _robot(client, seeded["robot"], headers)
    assert robot["activity"] == "idle" and robot["stop_latched"] is None


def test_a_stop_on_a_busy_machine_is_a_controlled_stop_that_does_not_latch(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers, target_force_n=12.0)
    with cpu_load(), request_flood(_reader(client, headers)):
        assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
        wait_for(
            lambda: any(e["state"] == "slide" for e in scan_state(client, scan_id, headers)["events"]),
            timeout_s=300,
            what="the board slide to begin",
        )
        assert client.post(f"/api/v1/scans/{scan_id}/stop", headers=headers).status_code == 200
        scan = wait_for_state(client, scan_id, headers, ("done", "aborted"), timeout_s=120)
    assert scan["state"] == "done" and scan["abort_reason"] is None, scan["abort_reason"]
    assert "stopping" in [e["state"] for e in scan["events"]]
    robot = _robot(client, seeded["robot"], headers)
    assert robot["activity"] == "idle" and robot["stop_latched"] is None  # a person's stop does not latch
