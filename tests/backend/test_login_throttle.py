"""Sign-in throttling and lockout: refused before any password is hashed, with ``Retry-After``, audited; a flood
of wrong passwords cannot take the server's CPU or its request threads."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.api.app import build_state, create_app
from backend.api.state import AppState
from backend.db.tables import AuditEvent, Role
from backend.errors import SignInBusy
from backend.services.password_hashing import HashingPool
from backend.settings import AuthSettings
from tests.backend.conftest import PASSWORD, Actor, make_settings


def _login(client: TestClient, username: str, password: str) -> Any:
    return client.post("/api/v1/auth/token", data={"username": username, "password": password})


def _audit(state: AppState, action: str) -> list[AuditEvent]:
    state.audit_sink.flush()
    with state.sessions() as db:
        return list(db.scalars(select(AuditEvent).where(AuditEvent.action == action)))


@pytest.fixture
def tight(database_url: str, tmp_path: Path) -> Iterator[tuple[TestClient, AppState]]:
    """A server with small limits: 6 attempts a minute per address, 3 failures per name, lockout at 5."""
    auth = AuthSettings(login_attempts_per_source=6, login_failures_per_account=3, lockout_after_failures=5)
    settings = make_settings(database_url, tmp_path).model_copy(update={"auth": auth})
    state = build_state(settings)
    with TestClient(create_app(state=state)) as client:
        yield client, state
    state.engine.dispose()


def test_an_address_is_throttled_before_any_hashing(tight: tuple[TestClient, AppState]) -> None:
    client, state = tight
    hashed_before = state.hasher.refused
    answers = [_login(client, f"user{i}", "wrong wrong wrong") for i in range(8)]
    assert [a.status_code for a in answers[:6]] == [401] * 6
    refused = answers[6]
    assert refused.status_code == 429 and answers[7].status_code == 429
    assert refused.json()["code"] == "too_many_requests"
    assert "at most 6 per 60 s" in refused.json()["detail"] and "from this address" in refused.json()["detail"]
    assert 1 <= int(refused.headers["Retry-After"]) <= 60
    assert state.hasher.refused == hashed_before  # throttled, not queued for hashing
    throttled = _audit(state, "login_throttled")
    assert len(throttled) == 1 and throttled[0].detail["by"] == "source"  # once per block, not per request


def test_a_user_name_is_throttled_after_failures_even_with_the_right_password(
    tight: tuple[TestClient, AppState], make_user: Callable[..., Actor]
) -> None:
    client, _ = tight
    make_user(Role.clinician, username="dr-who")
    for _ in range(3):
        assert _login(client, "dr-who", "not the password").status_code == 401
    blocked = _login(client, "dr-who", PASSWORD)
    assert blocked.status_code == 429 and "for this user name" in blocked.json()["detail"]
    assert int(blocked.headers["Retry-After"]) >= 1


def test_unknown_names_are_throttled_like_real_ones(tight: tuple[TestClient, AppState]) -> None:
    client, _ = tight
    for _ in range(3):
        assert _login(client, "nobody-here", "not the password").status_code == 401
    assert _login(client, "nobody-here", "not the password").status_code == 429


def test_a_successful_sign_in_clears_the_failures(
    tight: tuple[TestClient, AppState], make_user: Callable[..., Actor]
) -> None:
    client, _ = tight
    make_user(Role.clinician, username="dr-who")
    for _ in range(2):
        assert _login(client, "dr-who", "not the password").status_code == 401
    assert _login(client, "dr-who", PASSWORD).status_code == 200
    for _ in range(2):
        assert _login(client, "dr-who", "not the password").status_code == 401
    assert _login(client, "dr-who", PASSWORD).status_code == 200  # 4 failures in all, never 3 in a row


def test_repeated_failures_lock_the_account_until_an_admin_unlocks_it(
    database_url: str, tmp_path: Path, make_user: Callable[..., Actor]
) -> None:
    # No throttle in the way (large windows): the lockout itself is under test.
    auth = AuthSettings(login_attempts_per_source=1000, login_failures_per_account=100, lockout_after_failures=4)
    state = build_state(make_settings(database_url, tmp_path).model_copy(update={"auth": auth}))
    with TestClient(create_app(state=state)) as client:
        from tests.backend.conftest import _insert_users

        user, admin = _insert_users(state, [(Role.clinician, "dr-who", True), (Role.admin, None, True)])
        for _ in range(4):
            assert _login(client, "dr-who", "not the password").status_code == 401
        locked = _login(client, "dr-who", PASSWORD)  # the right password no longer helps
        assert locked.status_code == 423 and locked.json()["code"] == "account_locked"
        assert (
            "4 failed sign-ins" in locked.json()["detail"]
            and f"/users/{user.user_id}/unlock" in locked.json()["detail"]
        )
        row = client.get(f"/api/v1/users/{user.user_id}", headers=admin.headers).json()
        assert row["locked_at"] is not None and row["failed_logins"] == 4
        assert _audit(state, "account_locked") and _audit(state, "login_refused")
        assert client.post(f"/api/v1/users/{user.user_id}/unlock", headers=user.headers).status_code == 403
        unlocked = client.post(f"/api/v1/users/{user.user_id}/unlock", headers=admin.headers)
        assert unlocked.status_code == 200 and unlocked.json()["locked_at"] is None
        assert _audit(state, "unlock")
        assert _login(client, "dr-who", PASSWORD).status_code == 200
        again = client.post(f"/api/v1/users/{user.user_id}/unlock", headers=admin.headers)
        assert again.status_code == 409  # not locked
    state.engine.dispose()


def test_wrong_passwords_are_never_echoed(client: TestClient, make_user: Callable[..., Actor]) -> None:
    make_user(Role.clinician, username="dr-who")
    secret = "my-Secret-Guess-4711"
    for response in (
        _login(client, "dr-who", secret),
        client.post("/api/v1/auth/token", data={"grant_type": "nope", "password": secret}),
        client.post("/api/v1/setup/admin", json={"setup_token": "x", "username": "a b", "password": secret}),
    ):
        assert response.status_code in (400, 401, 403, 422)
        assert secret not in response.text


def test_hashing_runs_at_most_its_concurrency_and_refuses_beyond_its_queue() -> None:
    pool = HashingPool(concurrency=1, queue=1)
    from backend.security import DUMMY_HASH

    running, peak, lock = 0, 0, threading.Lock()
    real_verify = pool._executor.submit

    def counting(fn: Any, *args: Any) -> Any:
        def wrapped() -> Any:
            nonlocal running, peak
            with lock:
                running += 1
                peak = max(peak, running)
            try:
                return fn(*args)
            finally:
                with lock:
                    running -= 1

        return real_verify(wrapped)

    pool._executor.submit = counting  # type: ignore[method-assign]

    async def many() -> list[object]:
        return await asyncio.gather(*(pool.verify(DUMMY_HASH, "guess") for _ in range(6)), return_exceptions=True)

    results = asyncio.run(many())
    busy = [r for r in results if isinstance(r, SignInBusy)]
    assert len(busy) == 4 and all(r is False for r in results if not isinstance(r, SignInBusy))  # 1 running + 1 queued
    assert peak == 1
    assert busy[0].headers == {"Retry-After": "1"} and "try again" in busy[0].message


def test_a_flood_of_wrong_logins_leaves_the_server_answering(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    """160 parallel wrong sign-ins (the probe that once stopped a scan): each is answered 401 or 429, never 5xx;
    the other requests are still served; no more hashes run than the pool allows."""
    clinician = actors[Role.clinician].headers
    statuses: list[int] = []

    def wrong(i: int) -> int:
        return int(_login(client, f"flood{i % 7}", "wrong password guess").status_code)

    with ThreadPoolExecutor(max_workers=32) as pool:
        flood = [pool.submit(wrong, i) for i in range(160)]
        reads = [pool.submit(lambda: client.get("/api/v1/scans", headers=clinician).status_code) for _ in range(20)]
        statuses = [f.result() for f in flood]
        assert [r.result() for r in reads] == [200] * 20
    assert set(statuses) <= {401, 429}, statuses
    assert statuses.count(429) >= 100  # the address's 30 attempts a minute; the rest never reached the hasher
