from __future__ import annotations

import datetime as dt
from collections.abc import Callable

from fastapi.testclient import TestClient

from backend.db.tables import Role
from backend.security import issue_token
from tests.backend.conftest import PASSWORD, SECRET, SETUP_TOKEN, Actor

ADMIN = {"username": "root-admin", "password": "a long enough secret", "full_name": "First Admin"}


def test_first_start_leads_to_creating_the_first_admin(client: TestClient) -> None:
    status = client.get("/api/v1/setup").json()
    assert status["needs_admin"] is True and "setup" in status["message"]
    wrong = client.post("/api/v1/setup/admin", json={**ADMIN, "setup_token": "guess"})
    assert wrong.status_code == 403
    created = client.post("/api/v1/setup/admin", json={**ADMIN, "setup_token": SETUP_TOKEN})
    assert created.status_code == 201 and created.json()["role"] == "admin"
    assert client.get("/api/v1/setup").json()["needs_admin"] is False
    again = client.post("/api/v1/setup/admin", json={**ADMIN, "username": "second", "setup_token": SETUP_TOKEN})
    assert again.status_code == 409
    token = client.post("/api/v1/auth/token", data={"username": ADMIN["username"], "password": ADMIN["password"]})
    assert token.status_code == 200 and token.json()["role"] == "admin"


def test_there_is_no_default_account(client: TestClient) -> None:
    for username, password in (("admin", "admin"), ("admin", "password"), ("root", "root")):
        assert client.post("/api/v1/auth/token", data={"username": username, "password": password}).status_code == 401


def test_short_passwords_are_refused(client: TestClient) -> None:
    response = client.post("/api/v1/setup/admin", json={**ADMIN, "password": "short", "setup_token": SETUP_TOKEN})
    assert response.status_code == 422 and "password" in response.json()["detail"]


def test_sign_in_gives_a_token_that_works(client: TestClient, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    response = client.post("/api/v1/auth/token", data={"username": "dr-who", "password": PASSWORD})
    assert response.status_code == 200
    body = response.json()
    assert body["token_type"] == "bearer" and 60 <= body["expires_in"] <= 3600
    me = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {body['access_token']}"})
    assert me.json()["username"] == "dr-who"


def test_wrong_password_and_unknown_user_look_the_same(client: TestClient, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    wrong = client.post("/api/v1/auth/token", data={"username": "dr-who", "password": "not the password"})
    unknown = client.post("/api/v1/auth/token", data={"username": "nobody", "password": "not the password"})
    assert wrong.status_code == unknown.status_code == 401
    assert wrong.json()["detail"] == unknown.json()["detail"]


def test_deactivated_users_are_locked_out(client: TestClient, make_user: Callable[..., Actor]) -> None:
    user = make_user(Role.clinician, username="gone", active=False)
    assert client.post("/api/v1/auth/token", data={"username": "gone", "password": PASSWORD}).status_code == 401
    assert client.get("/api/v1/auth/me", headers=user.headers).status_code == 401


def test_expired_and_forged_tokens_are_refused(client: TestClient, make_user: Callable[..., Actor]) -> None:
    user = make_user(Role.admin)
    past = dt.datetime.now(dt.UTC) - dt.timedelta(hours=2)
    expired = issue_token(user.user_id, Role.admin, SECRET, 60, now=past, session_id=user.session_id)
    forged = issue_token(
        user.user_id, Role.admin, "some-other-key-that-is-long-enough-000", 900, session_id=user.session_id
    )
    for token, needle in ((expired, "expired"), (forged, "not valid"), ("garbage", "not valid")):
        response = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {token}"})
        assert response.status_code == 401 and needle in response.json()["detail"]


def test_the_role_comes_from_the_database_not_the_token(client: TestClient, make_user: Callable[..., Actor]) -> None:
    clinician = make_user(Role.clinician)
    # a token claiming more than the user has
    claims_admin = issue_token(clinician.user_id, Role.admin, SECRET, 900, session_id=clinician.session_id)
    response = client.get("/api/v1/users", headers={"Authorization": f"Bearer {claims_admin}"})
    assert response.status_code == 403


def test_admin_manages_users(client: TestClient, actors: dict[Role, Actor]) -> None:
    admin = actors[Role.admin]
    created = client.post(
        "/api/v1/users",
        json={"username": "hl7-gateway", "password": "integration secret", "role": "integration"},
        headers=admin.headers,
    )
    assert created.status_code == 201
    user_id = created.json()["id"]
    assert (
        client.patch(f"/api/v1/users/{user_id}", json={"is_active": False}, headers=admin.headers).json()["is_active"]
        is False
    )
    taken = client.post(
        "/api/v1/users",
        json={"username": "hl7-gateway", "password": "integration secret", "role": "clinician"},
        headers=admin.headers,
    )
    assert taken.status_code == 409
    self_demote = client.patch(f"/api/v1/users/{admin.user_id}", json={"role": "clinician"}, headers=admin.headers)
    assert self_demote.status_code == 409


def test_failed_sign_ins_are_audited(client: TestClient, actors: dict[Role, Actor]) -> None:
    client.post("/api/v1/auth/token", data={"username": "mallory", "password": "guess guess"})
    events = client.get("/api/v1/audit?resource=user", headers=actors[Role.admin].headers).json()["items"]
    assert any(e["action"] == "login_failed" and e["detail"]["username"] == "mallory" for e in events)
