"""A patient edit is audited with each field's old and new value; the record's history lists them; hospital
systems (integration) may keep demographics current, technicians may not."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import Actor


def test_an_edit_is_audited_with_old_and_new_values_and_shows_in_the_history(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    pid = seeded["patient"]
    before = client.get(f"/api/v1/patients/{pid}", headers=clinician).json()
    response = client.patch(f"/api/v1/patients/{pid}", json={"weight_kg": before["weight_kg"] + 4.0}, headers=clinician)
    assert response.status_code == 200 and response.json()["bmi"] > before["bmi"]
    hl7 = client.patch(
        f"/api/v1/patients/{pid}", json={"family_name": "Doe-Smith"}, headers=actors[Role.integration].headers
    )
    assert hl7.status_code == 200, hl7.text
    refused = client.patch(
        f"/api/v1/patients/{pid}", json={"family_name": "X"}, headers=actors[Role.technician].headers
    )
    assert refused.status_code == 403

    history = client.get(f"/api/v1/patients/{pid}/history", headers=clinician).json()
    updates = [e for e in history if e["action"] == "update"]
    assert [e["detail"]["changes"] for e in updates] == [
        {"family_name": [before["family_name"], "Doe-Smith"]},
        {"weight_kg": [before["weight_kg"], before["weight_kg"] + 4.0]},
    ]
    assert updates[0]["username"].startswith("integration-") and updates[1]["username"].startswith("clinician-")
    assert all(e["action"] != "read" for e in history)


def test_an_admin_changes_a_role_and_sets_a_new_password_both_audited(
    client: TestClient, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    created = client.post(
        "/api/v1/users", json={"username": "dr-who", "password": "first password 1", "role": "clinician"}, headers=admin
    ).json()
    assert client.patch(f"/api/v1/users/{created['id']}", json={"role": "technician"}, headers=admin).status_code == 200
    assert (
        client.patch(
            f"/api/v1/users/{created['id']}", json={"password": "second password 2"}, headers=admin
        ).status_code
        == 200
    )
    assert (
        client.post("/api/v1/auth/token", data={"username": "dr-who", "password": "first password 1"}).status_code
        == 401
    )
    token = client.post("/api/v1/auth/token", data={"username": "dr-who", "password": "second password 2"})
    assert token.status_code == 200 and token.json()["role"] == "technician"
    trail = client.get(
        "/api/v1/audit",
        params={"resource": "user", "resource_id": str(created["id"]), "action": "update"},
        headers=admin,
    ).json()["items"]
    assert [e["detail"] for e in trail] == [
        {"password": "changed", "sessions_ended": 0},  # a new password or role ends the account's sessions (none here)
        {"role": "clinician → technician", "sessions_ended": 0},
    ]
