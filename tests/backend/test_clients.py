"""Machine clients (OAuth 2.0 client credentials): scoped tokens, secret rotation, revocation; every refusal is a
clear 4xx with the reason, audited, and changes nothing."""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.api.state import AppState
from backend.db.tables import AuditEvent, Role
from tests.backend.conftest import PATIENT, Actor


def _client(client: TestClient, admin: dict[str, str], integration: Actor, scopes: list[str]) -> dict[str, Any]:
    made = client.post(
        "/api/v1/clients",
        json={"name": "ris-gateway", "user_id": integration.user_id, "scopes": scopes},
        headers=admin,
    )
    assert made.status_code == 201, made.text
    return dict(made.json())


def _token(client: TestClient, client_id: str, secret: str, scope: str = "") -> Any:
    data = {"grant_type": "client_credentials", "client_id": client_id, "client_secret": secret}
    if scope:
        data["scope"] = scope
    return client.post("/api/v1/auth/token", data=data)


def _bearer(response: Any) -> dict[str, str]:
    assert response.status_code == 200, response.text
    return {"Authorization": f"Bearer {response.json()['access_token']}"}


def _audit(state: AppState, action: str) -> list[AuditEvent]:
    state.audit_sink.flush()
    with state.sessions() as db:
        return list(db.scalars(select(AuditEvent).where(AuditEvent.action == action)))


def test_a_client_gets_a_token_limited_to_its_scopes(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    made = _client(client, admin, actors[Role.integration], ["patients:read"])
    assert made["client_secret"] and made["client"]["client_id"].startswith("sc_")
    token = _token(client, made["client"]["client_id"], made["client_secret"])
    assert token.json()["scope"] == "patients:read" and token.json().get("refresh_token") is None
    headers = _bearer(token)
    assert client.get("/api/v1/patients", headers=headers).status_code == 200
    refused = client.post("/api/v1/patients", json=PATIENT, headers=headers)
    assert refused.status_code == 403 and "patients:write" in refused.json()["detail"]
    assert client.get("/api/v1/patients", headers=admin).json()["total"] == 0  # nothing was created
    assert client.get("/api/v1/scans", headers=headers).status_code == 403  # reports:read not granted
    assert client.post("/api/v1/robots/1/stop", headers=headers).status_code == 403  # never a robot
    assert any(e.detail.get("client_id") == made["client"]["id"] for e in _audit(state, "refused"))
    assert _audit(state, "client_token")


def test_wrong_secrets_unknown_clients_and_extra_scopes_are_refused(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    made = _client(client, actors[Role.admin].headers, actors[Role.integration], ["patients:read"])
    client_id = made["client"]["client_id"]
    wrong = _token(client, client_id, "not-the-secret")
    assert wrong.status_code == 401 and wrong.json()["code"] == "invalid_client"
    assert "not-the-secret" not in wrong.text
    unknown = _token(client, "sc_nobody", made["client_secret"])
    assert unknown.status_code == 401 and unknown.json()["detail"] == wrong.json()["detail"]
    extra = _token(client, client_id, made["client_secret"], scope="patients:read reports:read")
    assert extra.status_code == 400 and extra.json()["code"] == "invalid_scope"
    assert "reports:read" in extra.json()["detail"]
    assert len(_audit(state, "client_auth_failed")) == 3
    unsupported = client.post("/api/v1/auth/token", data={"grant_type": "implicit"})
    assert unsupported.status_code == 400 and unsupported.json()["code"] == "unsupported_grant_type"


def test_clients_act_only_as_integration_accounts(client: TestClient, actors: dict[Role, Actor]) -> None:
    response = client.post(
        "/api/v1/clients",
        json={"name": "x", "user_id": actors[Role.clinician].user_id, "scopes": ["patients:read"]},
        headers=actors[Role.admin].headers,
    )
    assert response.status_code == 422 and "clients act as integration" in response.json()["detail"]
    bad_scope = client.post(
        "/api/v1/clients",
        json={"name": "x", "user_id": actors[Role.integration].user_id, "scopes": ["robots:stop"]},
        headers=actors[Role.admin].headers,
    )
    assert bad_scope.status_code == 422


def test_a_deactivated_client_loses_its_tokens_at_once(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    made = _client(client, admin, actors[Role.integration], ["patients:read", "reports:read"])
    headers = _bearer(_token(client, made["client"]["client_id"], made["client_secret"]))
    assert client.get("/api/v1/patients", headers=headers).status_code == 200
    off = client.patch(f"/api/v1/clients/{made['client']['id']}", json={"is_active": False}, headers=admin)
    assert off.status_code == 200 and off.json()["is_active"] is False
    assert client.get("/api/v1/patients", headers=headers).status_code == 401
    again = _token(client, made["client"]["client_id"], made["client_secret"])
    assert again.status_code == 401 and "deactivated" in again.json()["detail"]


def test_a_narrowed_client_loses_the_scope_from_its_existing_tokens(
    client: TestClient, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    made = _client(client, admin, actors[Role.integration], ["patients:read", "reports:read"])
    headers = _bearer(_token(client, made["client"]["client_id"], made["client_secret"]))
    assert client.get("/api/v1/scans", headers=headers).status_code == 200
    client.patch(f"/api/v1/clients/{made['client']['id']}", json={"scopes": ["patients:read"]}, headers=admin)
    assert client.get("/api/v1/scans", headers=headers).status_code == 403
    assert client.get("/api/v1/patients", headers=headers).status_code == 200


def test_a_rotated_secret_keeps_the_old_one_working_for_its_grace(
    client: TestClient, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    made = _client(client, admin, actors[Role.integration], ["patients:read"])
    client_id, old = made["client"]["client_id"], made["client_secret"]
    rotated = client.post(f"/api/v1/clients/{made['client']['id']}/rotate-secret", headers=admin)
    assert rotated.status_code == 200
    new = rotated.json()["client_secret"]
    assert new != old and rotated.json()["client"]["previous_secret_expires_at"] is not None
    assert _token(client, client_id, new).status_code == 200
    assert _token(client, client_id, old).status_code == 200  # within client_secret_grace_s (24 h)
    now = client.post(
        f"/api/v1/clients/{made['client']['id']}/rotate-secret", json={"previous_valid_s": 0}, headers=admin
    )
    newest = now.json()["client_secret"]
    assert _token(client, client_id, new).status_code == 401  # no grace asked: the previous one ends now
    assert _token(client, client_id, old).status_code == 401
    assert _token(client, client_id, newest).status_code == 200
