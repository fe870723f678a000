"""Sign-in sessions: refresh tokens that rotate, replay that ends the session, logout and revocation that end
access tokens at once (not 15 minutes later)."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable

from fastapi.testclient import TestClient
from httpx import Response
from sqlalchemy import select, update

from backend.api.state import AppState
from backend.db.tables import AuditEvent, AuthSession, Role
from tests.backend.conftest import PASSWORD, Actor


def _sign_in(client: TestClient, username: str, password: str = PASSWORD) -> dict[str, object]:
    response = client.post(
        "/api/v1/auth/token", data={"grant_type": "password", "username": username, "password": password}
    )
    assert response.status_code == 200, response.text
    return dict(response.json())


def _bearer(token: dict[str, object]) -> dict[str, str]:
    return {"Authorization": f"Bearer {token['access_token']}"}


def _refresh(client: TestClient, refresh_token: object) -> Response:
    return client.post("/api/v1/auth/token", data={"grant_type": "refresh_token", "refresh_token": refresh_token})


def _actions(state: AppState, action: str) -> list[AuditEvent]:
    state.audit_sink.flush()
    with state.sessions() as db:
        return list(db.scalars(select(AuditEvent).where(AuditEvent.action == action)))


def test_a_refresh_token_gives_new_tokens_once(client: TestClient, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    first = _sign_in(client, "dr-who")
    assert first["refresh_token"] and 0 < int(str(first["refresh_expires_in"])) <= 1800
    renewed = _refresh(client, first["refresh_token"])
    assert renewed.status_code == 200, renewed.text
    second = renewed.json()
    assert second["refresh_token"] != first["refresh_token"] and second["access_token"] != first["access_token"]
    assert client.get("/api/v1/auth/me", headers=_bearer(second)).json()["username"] == "dr-who"
    assert _refresh(client, "no-such-session.x").status_code == 401


def test_a_replayed_refresh_token_ends_the_session(
    client: TestClient, state: AppState, make_user: Callable[..., Actor]
) -> None:
    make_user(Role.clinician, username="dr-who")
    first = _sign_in(client, "dr-who")
    second = _refresh(client, first["refresh_token"]).json()
    replay = _refresh(client, first["refresh_token"])  # the old one again: someone else holds a copy
    assert replay.status_code == 401 and "already used" in replay.json()["detail"]
    assert replay.json()["code"] == "invalid_grant"
    # Both parties are out: the newer refresh token and its access token no longer work.
    assert _refresh(client, second["refresh_token"]).status_code == 401
    assert client.get("/api/v1/auth/me", headers=_bearer(second)).status_code == 401
    assert _actions(state, "refresh_reuse")


def test_logout_ends_the_access_token_at_once(client: TestClient, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    token = _sign_in(client, "dr-who")
    assert client.get("/api/v1/patients", headers=_bearer(token)).status_code == 200
    assert client.post("/api/v1/auth/logout", headers=_bearer(token)).status_code == 204
    gone = client.get("/api/v1/patients", headers=_bearer(token))
    assert gone.status_code == 401 and "signed out" in gone.json()["detail"]
    assert _refresh(client, token["refresh_token"]).status_code == 401


def test_a_password_change_ends_every_session(
    client: TestClient, actors: dict[Role, Actor], make_user: Callable[..., Actor]
) -> None:
    user = make_user(Role.clinician, username="dr-who")
    phone, desk = _sign_in(client, "dr-who"), _sign_in(client, "dr-who")
    changed = client.patch(
        f"/api/v1/users/{user.user_id}",
        json={"password": "violet meadow 83 lantern"},
        headers=actors[Role.admin].headers,
    )
    assert changed.status_code == 200 and changed.json()["password_changed_at"] is not None
    for token in (phone, desk):
        assert client.get("/api/v1/auth/me", headers=_bearer(token)).status_code == 401
        assert _refresh(client, token["refresh_token"]).status_code == 401
    assert _sign_in(client, "dr-who", "violet meadow 83 lantern")["access_token"]


def test_deactivation_ends_every_session(
    client: TestClient, actors: dict[Role, Actor], make_user: Callable[..., Actor]
) -> None:
    user = make_user(Role.clinician, username="dr-who")
    token = _sign_in(client, "dr-who")
    off = client.patch(f"/api/v1/users/{user.user_id}", json={"is_active": False}, headers=actors[Role.admin].headers)
    assert off.status_code == 200
    assert client.get("/api/v1/auth/me", headers=_bearer(token)).status_code == 401
    assert _refresh(client, token["refresh_token"]).status_code == 401


def test_an_admin_ends_someones_sessions(
    client: TestClient, actors: dict[Role, Actor], make_user: Callable[..., Actor]
) -> None:
    user = make_user(Role.technician, username="tech")
    token = _sign_in(client, "tech")
    ended = client.post(f"/api/v1/users/{user.user_id}/revoke-sessions", headers=actors[Role.admin].headers)
    assert ended.status_code == 200 and ended.json()["sessions_ended"] >= 2  # the fixture's and this one
    assert client.get("/api/v1/auth/me", headers=_bearer(token)).status_code == 401


def test_people_change_their_own_password(client: TestClient, state: AppState, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    token = _sign_in(client, "dr-who")
    wrong = client.post(
        "/api/v1/auth/password",
        json={"current_password": "not it at all", "new_password": "violet meadow 83 lantern"},
        headers=_bearer(token),
    )
    assert wrong.status_code == 401 and "nothing was changed" in wrong.json()["detail"]
    weak = client.post(
        "/api/v1/auth/password",
        json={"current_password": PASSWORD, "new_password": "password12"},
        headers=_bearer(token),
    )
    assert weak.status_code == 422 and "password12" not in weak.text
    done = client.post(
        "/api/v1/auth/password",
        json={"current_password": PASSWORD, "new_password": "violet meadow 83 lantern"},
        headers=_bearer(token),
    )
    assert done.status_code == 200 and done.json()["sessions_ended"] >= 1
    assert client.get("/api/v1/auth/me", headers=_bearer(token)).status_code == 401  # sign in again
    assert _sign_in(client, "dr-who", "violet meadow 83 lantern")
    assert _actions(state, "change_password") and _actions(state, "change_password_refused")


def test_an_idle_session_expires(client: TestClient, state: AppState, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    token = _sign_in(client, "dr-who")
    session_id = str(token["refresh_token"]).partition(".")[0]
    with state.sessions() as db:  # as if the refresh token had gone unused past session_idle_s
        past = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
        db.execute(update(AuthSession).where(AuthSession.id == session_id).values(idle_expires_at=past))
        db.commit()
    expired = _refresh(client, token["refresh_token"])
    assert expired.status_code == 401 and "expired" in expired.json()["detail"]


def test_a_session_ends_at_its_maximum_length(
    client: TestClient, state: AppState, make_user: Callable[..., Actor]
) -> None:
    make_user(Role.clinician, username="dr-who")
    token = _sign_in(client, "dr-who")
    session_id = str(token["refresh_token"]).partition(".")[0]
    with state.sessions() as db:
        past = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
        db.execute(update(AuthSession).where(AuthSession.id == session_id).values(expires_at=past))
        db.commit()
    state.principals.invalidate_session(session_id)
    assert client.get("/api/v1/auth/me", headers=_bearer(token)).status_code == 401
