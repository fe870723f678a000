"""Teach sessions, demonstrations in the recorder's format, background fitting, approval, use by a scan."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from controller.impedance.demonstration import to_document
from controller.impedance.expert import SimulatedExpert
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, wait_for


def _session(client: TestClient, robot_id: int, headers: dict[str, str]) -> dict[str, Any]:
    body = {"robot_id": robot_id, "subject_kind": "phantom", "phantom_name": "parametric-back"}
    response = client.post("/api/v1/demonstrations/sessions", json=body, headers=headers)
    assert response.status_code == 201, response.text
    return response.json()  # type: ignore[no-any-return]


def test_teach_session_upload_fit_approve_and_scan(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor], make_user: Any
) -> None:
    tech, clinician = actors[Role.technician].headers, actors[Role.clinician].headers
    session = _session(client, seeded["robot"], tech)
    assert client.get(f"/api/v1/robots/{seeded['robot']}", headers=tech).json()["activity"] == "teaching"
    expert = SimulatedExpert(seed=3)
    uploaded = client.post(
        f"/api/v1/demonstrations/sessions/{session['id']}/demonstrations",
        json=to_document(expert.demonstration(0)),
        headers=tech,
    )
    assert uploaded.status_code == 201, uploaded.text
    assert uploaded.json()["format"] == "sonospine.demo/1" and uploaded.json()["samples"] > 100
    simulated = client.post(
        f"/api/v1/demonstrations/sessions/{session['id']}/simulate", json={"count": 4, "seed": 3}, headers=tech
    )
    assert simulated.status_code == 201, simulated.text
    demos = client.get(f"/api/v1/demonstrations/sessions/{session['id']}/demonstrations", headers=tech).json()
    assert [d["seq"] for d in demos] == [1, 2, 3, 4, 5]
    stopped = client.post(f"/api/v1/demonstrations/sessions/{session['id']}/stop", headers=tech)
    assert stopped.json()["state"] == "stopped" and stopped.json()["demonstrations"] == 5

    fit = client.post(
        "/api/v1/gain-models",
        json={"name": "back v1", "session_id": session["id"], "demonstration_ids": [d["id"] for d in demos]},
        headers=tech,
    )
    assert fit.status_code == 202, fit.text
    model_id = fit.json()["id"]
    model = wait_for(
        lambda: (m := client.get(f"/api/v1/gain-models/{model_id}", headers=tech).json())["state"] != "fitting" and m,
        what="the fit",
    )
    assert model["state"] == "ready", model
    assert model["progress"] == 1.0 and model["statistics"]["demonstrations"] == 5 and not model["approved"]
    gains = client.get(f"/api/v1/gain-models/{model_id}/gains", headers=clinician).json()
    assert gains["schema"] == "sonospine.gains/1"

    unapproved = client.post(
        "/api/v1/scans",
        json={
            "patient_id": seeded["patient"],
            "robot_id": seeded["robot"],
            "preset_id": seeded["preset"],
            "gain_model_id": model_id,
        },
        headers=clinician,
    )
    assert unapproved.status_code == 422 and "not approved" in unapproved.json()["detail"]
    approve_url, confirm = f"/api/v1/gain-models/{model_id}/approve", {"confirm": True}
    assert client.post(approve_url, json=confirm, headers=clinician).status_code == 403
    assert client.post(approve_url, json=confirm, headers=tech).status_code == 409  # the one who fitted it
    second = make_user(Role.technician)
    approved = client.post(approve_url, json=confirm, headers=second.headers)
    assert approved.status_code == 200 and approved.json()["approved"] is True
    assert approved.json()["approved_by_id"] == second.user_id
    assert client.post(approve_url, json=confirm, headers=second.headers).status_code == 409
    scan_id = create_scan(client, seeded, clinician, gain_model_id=model_id)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician).status_code == 200
    scan = wait_for(
        lambda: (s := client.get(f"/api/v1/scans/{scan_id}", headers=clinician).json())["state"] == "done" and s,
        what="the scan",
    )
    assert scan["gain_model_id"] == model_id and scan["report"]["target_force_n"] == 10.0
    gains_file = Path(scan["report"]["gains_file"])  # what the job was handed: the approved model's file
    assert gains_file.is_absolute() and hashlib.sha256(gains_file.read_bytes()).hexdigest() == model["gains_sha256"]


def test_invalid_demonstrations_are_refused(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    tech = actors[Role.technician].headers
    session = _session(client, seeded["robot"], tech)
    url = f"/api/v1/demonstrations/sessions/{session['id']}/demonstrations"
    doc = to_document(SimulatedExpert(seed=1).demonstration(0))
    wrong_schema = client.post(url, json={**doc, "schema": "sonospine.demo/0"}, headers=tech)
    assert wrong_schema.status_code == 422 and "sonospine.demo/1" in wrong_schema.json()["detail"]
    doc["samples"]["p_world_probe_m"][5][0] = None
    nan = client.post(url, json=doc, headers=tech)
    assert nan.status_code == 422
    assert client.get(url, headers=tech).json() == []


def test_a_fit_with_too_few_demonstrations_fails_with_the_reason(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    tech = actors[Role.technician].headers
    session = _session(client, seeded["robot"], tech)
    demos = client.post(
        f"/api/v1/demonstrations/sessions/{session['id']}/simulate", json={"count": 2}, headers=tech
    ).json()
    fit = client.post(
        "/api/v1/gain-models",
        json={"name": "thin", "session_id": session["id"], "demonstration_ids": [d["id"] for d in demos]},
        headers=tech,
    ).json()
    model = wait_for(
        lambda: (m := client.get(f"/api/v1/gain-models/{fit['id']}", headers=tech).json())["state"] != "fitting" and m,
        what="the fit",
    )
    assert model["state"] == "failed" and "at least 4" in model["error"]
    approval = client.post(f"/api/v1/gain-models/{fit['id']}/approve", json={"confirm": True}, headers=tech)
    assert approval.status_code == 409


def test_demonstrations_of_another_session_are_refused(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor], admin: dict[str, str]
) -> None:
    tech = actors[Role.technician].headers
    first = _session(client, seeded["robot"], tech)
    demo = client.post(f"/api/v1/demonstrations/sessions/{first['id']}/simulate", json={"count": 1}, headers=tech)
    client.post(f"/api/v1/demonstrations/sessions/{first['id']}/stop", headers=tech)
    second = _session(client, seeded["robot"], tech)
    response = client.post(
        "/api/v1/gain-models",
        json={"name": "mixed", "session_id": second["id"], "demonstration_ids": [demo.json()[0]["id"]]},
        headers=tech,
    )
    assert response.status_code == 422 and f"belongs to session {first['id']}" in response.json()["detail"]


def test_one_teach_session_per_robot_and_none_during_a_scan(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    tech, clinician = actors[Role.technician].headers, actors[Role.clinician].headers
    session = _session(client, seeded["robot"], tech)
    again = client.post(
        "/api/v1/demonstrations/sessions",
        json={"robot_id": seeded["robot"], "subject_kind": "phantom", "phantom_name": "x"},
        headers=tech,
    )
    assert again.status_code == 409 and again.json()["code"] == "robot_busy"
    scan_id = create_scan(client, seeded, clinician)
    blocked = client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician)
    assert blocked.status_code == 409 and "teach session" in blocked.json()["detail"]
    robot_stop = client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=clinician)
    assert robot_stop.json()["stopped_session_id"] == session["id"]
    assert client.get(f"/api/v1/demonstrations/sessions/{session['id']}", headers=tech).json()["state"] == "stopped"


def test_simulated_demonstrations_need_a_sim_robot(client: TestClient, actors: dict[Role, Actor]) -> None:
    """A teach session on a real arm is refused while its teach mode is not driven end to end (no session exists to
    simulate into); the simulate endpoint keeps its own guard for sessions recorded before."""
    tech = actors[Role.technician].headers
    xarm = client.post(
        "/api/v1/robots", json={"name": "bay", "kind": "xarm", "address": "10.0.0.5"}, headers=tech
    ).json()
    body = {"robot_id": xarm["id"], "subject_kind": "phantom", "phantom_name": "parametric-back"}
    response = client.post("/api/v1/demonstrations/sessions", json=body, headers=tech)
    assert response.status_code == 409 and "not yet driven end to end" in response.json()["detail"]
