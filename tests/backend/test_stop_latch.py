"""The latched stop: after a started scan ends aborted the robot stays stopped until a person acknowledges it.

The ways a scan ends aborted while running (worker killed, safety self-stop, robot stop, restart) are in
test_supervision.py and test_scans.py; here, the latch itself: what it refuses, what releases it, what is
recorded, and what does not latch.
"""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import AuditEvent, Role, ScanState
from backend.services import scans
from tests.backend.conftest import Actor
from tests.backend.helpers import add_running_scan, create_scan, scan_state

REASON = "safety: force 31.0 N above the limit"


def _aborted_while_running(state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]) -> int:
    """A scan that started and ended aborted, recorded the way the supervisor records a worker's end."""
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)
        assert scans.finish(db, scan_id, report=None, reason=REASON) == ScanState.aborted
        return scan_id


def _robot(client: TestClient, robot_id: int, headers: dict[str, str]) -> dict[str, Any]:
    response = client.get(f"/api/v1/robots/{robot_id}", headers=headers)
    assert response.status_code == 200, response.text
    return response.json()  # type: ignore[no-any-return]


def test_an_aborted_scan_latches_its_robot_and_refuses_the_next_start(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    aborted = _aborted_while_running(state, seeded, actors)
    robot = _robot(client, seeded["robot"], clinician)
    assert robot["activity"] == "stopped"
    assert robot["stop_latched"]["reason"] == REASON and robot["stop_latched"]["scan_id"] == aborted
    assert robot["stop_latched"]["at"] is not None

    next_scan = create_scan(client, seeded, clinician)
    refused = client.post(f"/api/v1/scans/{next_scan}/start", headers=clinician)
    assert refused.status_code == 409 and refused.json()["code"] == "robot_stopped"
    detail = refused.json()["detail"]
    assert "'sim-1'" in detail and REASON in detail and f"scan {aborted}" in detail and "UTC" in detail
    assert "Acknowledge stop" in detail and f"/api/v1/robots/{seeded['robot']}/acknowledge" in detail
    assert scan_state(client, next_scan, clinician)["state"] == "queued"  # nothing changed, nothing moved


def test_acknowledging_releases_the_robot_records_who_and_starts_nothing(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician]
    aborted = _aborted_while_running(state, seeded, actors)
    next_scan = create_scan(client, seeded, clinician.headers)
    response = client.post(
        f"/api/v1/robots/{seeded['robot']}/acknowledge",
        json={"note": "probe checked, patient fine"},
        headers=clinician.headers,
    )
    assert response.status_code == 200, response.text
    assert response.json()["stop_latched"] is None and response.json()["activity"] == "idle"
    assert scan_state(client, next_scan, clinician.headers)["state"] == "queued"  # acknowledging starts nothing
    with state.sessions() as db:
        event = db.query(AuditEvent).filter_by(action="acknowledge_stop").one()
    assert event.user_id == clinician.user_id and event.resource == "robot"
    assert event.resource_id == str(seeded["robot"])
    assert event.detail["reason"] == REASON and event.detail["scan_id"] == aborted
    assert event.detail["note"] == "probe checked, patient fine"
    history = scan_state(client, aborted, clinician.headers)["events"]
    assert any("robot stop acknowledged by" in e["message"] for e in history)

    again = client.post(f"/api/v1/robots/{seeded['robot']}/acknowledge", headers=clinician.headers)
    assert again.status_code == 409 and "is not stopped" in again.json()["detail"]


def test_who_may_acknowledge(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    url = f"/api/v1/robots/{seeded['robot']}/acknowledge"
    _aborted_while_running(state, seeded, actors)
    denied = client.post(url, headers=actors[Role.integration].headers)
    assert denied.status_code == 403 and "integration" in denied.json()["detail"]
    for role in (Role.technician, Role.admin, Role.clinician):
        assert client.post(url, headers=actors[role].headers).status_code == 200
        _aborted_while_running(state, seeded, actors)


def test_a_teach_session_is_refused_on_a_stopped_robot(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    tech = actors[Role.technician].headers
    _aborted_while_running(state, seeded, actors)
    body = {"robot_id": seeded["robot"], "subject_kind": "phantom", "phantom_name": "parametric-back"}
    refused = client.post("/api/v1/demonstrations/sessions", json=body, headers=tech)
    assert refused.status_code == 409 and refused.json()["code"] == "robot_stopped"
    assert REASON in refused.json()["detail"]
    assert client.get("/api/v1/demonstrations/sessions", headers=tech).json()["total"] == 0
    assert client.post(f"/api/v1/robots/{seeded['robot']}/acknowledge", headers=tech).status_code == 200
    assert client.post("/api/v1/demonstrations/sessions", json=body, headers=tech).status_code == 201


def test_a_scan_aborted_before_it_started_does_not_latch(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, clinician)
    assert client.post(f"/api/v1/scans/{scan_id}/abort", headers=clinician).json()["state"] == "aborted"
    robot = _robot(client, seeded["robot"], clinician)
    assert robot["activity"] == "idle" and robot["stop_latched"] is None


def test_a_later_abort_keeps_the_first_unacknowledged_stop(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    first = _aborted_while_running(state, seeded, actors)
    _aborted_while_running(state, seeded, actors)
    robot = _robot(client, seeded["robot"], actors[Role.clinician].headers)
    assert robot["stop_latched"]["scan_id"] == first
