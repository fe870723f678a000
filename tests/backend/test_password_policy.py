"""The password policy refuses common and user-derived passwords (zxcvbn), says why, never repeats the password,
audits the refusal and creates or changes nothing."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.api.state import AppState
from backend.db.tables import AuditEvent, Role
from backend.errors import WeakPassword
from backend.services.password_policy import PasswordPolicy
from tests.backend.conftest import SETUP_TOKEN, Actor


@pytest.mark.parametrize(
    ("password", "why"),
    [
        ("aaaaaaaaaaaa", "too easy to guess"),
        ("123456789012", "too easy to guess"),
        ("password1234", "too easy to guess"),
        ("ward-nurse-7", "contains the user name"),  # the user name itself, with a digit
        ("WardNurse2024", "contains the user name"),  # the same, without its separator
        ("xx Ward Nurse xx", "contains the user name"),
        ("short", "use at least 12"),
        ("x" * 300, "use at most 256"),
    ],
)
def test_weak_passwords_are_refused_with_the_reason(password: str, why: str) -> None:
    with pytest.raises(WeakPassword) as refused:
        PasswordPolicy().check(password, username="ward-nurse", full_name="Ward Nurse")
    assert why in refused.value.message and password not in refused.value.message


def test_the_user_name_inside_the_password_is_refused() -> None:
    with pytest.raises(WeakPassword, match="contains the user name"):
        PasswordPolicy().check("dr-who-lantern-violet", username="dr-who")


def test_a_long_uncommon_phrase_is_accepted() -> None:
    PasswordPolicy().check("violet meadow 83 lantern", username="dr-who", full_name="Doctor Who")


def test_the_api_refuses_weak_passwords_audits_and_creates_nothing(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    admin = actors[Role.admin].headers
    before = client.get("/api/v1/users", headers=admin).json()["total"]
    for password in ("aaaaaaaaaa", "1234567890", "password12", "nurse-bailey"):
        response = client.post(
            "/api/v1/users",
            json={"username": "nurse-bailey", "password": password, "role": "clinician"},
            headers=admin,
        )
        assert response.status_code == 422, response.text
        assert response.json()["code"] == "weak_password" and "password" in response.json()["detail"]
        assert password not in response.text  # never echoed
    assert client.get("/api/v1/users", headers=admin).json()["total"] == before
    with state.sessions() as db:
        refused = db.scalars(select(AuditEvent).where(AuditEvent.action == "password_refused")).all()
    assert len(refused) == 4 and all(e.detail["username"] == "nurse-bailey" for e in refused)
    assert all("aaaaaaaaaa" not in str(e.detail) for e in refused)


def test_a_refused_first_admin_password_leaves_the_setup_open(client: TestClient) -> None:
    response = client.post(
        "/api/v1/setup/admin", json={"setup_token": SETUP_TOKEN, "username": "chief", "password": "password1234"}
    )
    assert response.status_code == 422 and "password1234" not in response.text
    assert client.get("/api/v1/setup").json()["needs_admin"] is True


def test_schema_errors_on_account_routes_never_show_the_value_and_are_audited(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    secret = "x" * 300  # over the schema's 256 characters
    response = client.post(
        "/api/v1/users",
        json={"username": "nurse-bailey", "password": secret, "role": "clinician"},
        headers=actors[Role.admin].headers,
    )
    assert response.status_code == 422 and "password" in response.json()["detail"]
    assert "xxxxxxxx" not in response.text
    state.audit_sink.flush()
    with state.sessions() as db:
        refused = db.scalars(select(AuditEvent).where(AuditEvent.action == "refused")).all()
    assert any(e.detail.get("path") == "/api/v1/users" for e in refused)
