"""The token endpoint's three grants (OAuth 2.0): a person's password, a refresh token, a client's credentials.

The order of a password sign-in is what keeps a flood of wrong passwords from starving the server:

1. the throttle (in memory, on the event loop): per source address and per user name, before anything else;
2. the account (a short database read): a locked account is refused here, still before any hashing;
3. the password, in the bounded hashing pool (``HashingPool``: one hash at a time by default, a short queue,
   429 beyond it) — never on the event loop, never in the request thread pool;
4. the outcome (a short database write): a failure counts towards the lockout; a success starts a session.

Every refusal is audited: failures and lockouts with the transaction that counts them, throttled attempts once
per block through the group commit (a flood must not cost a disk sync per request).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from starlette.concurrency import run_in_threadpool

from backend.db.base import utcnow
from backend.db.engine import session_scope
from backend.db.tables import OAuthClient, User
from backend.errors import AccountLocked, InvalidGrant, TooManyRequests, Unauthorized
from backend.schemas.users import Token
from backend.security import issue_token
from backend.services import audit, auth_sessions, clients, users

if TYPE_CHECKING:
    from backend.api.state import AppState


@dataclass(frozen=True)
class TokenRequest:
    """The form of ``POST /auth/token`` (``application/x-www-form-urlencoded``, RFC 6749 §4.3, §4.4, §6)."""

    grant_type: str
    source: str  # the client's address
    username: str = ""
    password: str = ""
    refresh_token: str = ""
    client_id: str = ""
    client_secret: str = ""
    scope: str = ""


async def exchange(state: AppState, form: TokenRequest) -> Token:
    if form.grant_type == "password":
        return await _password(state, form)
    if form.grant_type == "refresh_token":
        return await run_in_threadpool(_refresh, state, form)
    if form.grant_type == "client_credentials":
        return await run_in_threadpool(_client_credentials, state, form)
    raise InvalidGrant(
        f"grant_type={form.grant_type[:40]!r} is not supported; use password, refresh_token or client_credentials",
        code="unsupported_grant_type",
        status_code=400,
    )


def _throttled(state: AppState, form: TokenRequest, name: str) -> None:
    refusal = state.throttle.admit(form.source, name)
    if refusal is None:
        return
    settings = state.settings.auth
    limit, window = (
        (settings.login_attempts_per_source, settings.source_window_s)
        if refusal.kind == "source"
        else (settings.login_failures_per_account, settings.account_window_s)
    )
    if refusal.first:
        detail = {"username": name[:64], "source": form.source[:64], "by": refusal.kind, "grant": form.grant_type}
        state.audit_sink.put(audit.entry(None, "login_throttled", "user", None, detail, username=name))
    raise TooManyRequests(refusal.message(limit, window), refusal.retry_after_s)


async def _password(state: AppState, form: TokenRequest) -> Token:
    if not form.username or not form.password:
        raise InvalidGrant("give username and password (grant_type=password)", code="invalid_request", status_code=400)
    _throttled(state, form, form.username)
    try:
        found = await run_in_threadpool(_candidate, state, form.username)
    except AccountLocked:
        state.throttle.failed(form.username)  # attempts on a locked account fill its window too: no audit flood
        raise
    ok = await state.hasher.verify(found.password_hash, form.password)
    if not ok or found.user_id is None:
        state.throttle.failed(form.username)
        await run_in_threadpool(_failed, state, form, found.user_id)
        raise Unauthorized(users.WRONG_CREDENTIALS)
    state.throttle.succeeded(form.username)
    return await run_in_threadpool(_start_session, state, form, found.user_id)


def _candidate(state: AppState, username: str) -> users.SignInCandidate:
    with state.sessions() as db:
        return users.candidate(db, username)


def _failed(state: AppState, form: TokenRequest, user_id: int | None) -> None:
    with state.sessions() as db:
        users.sign_in_failed(db, form.username, user_id, form.source, state.settings.auth.lockout_after_failures)


def _start_session(state: AppState, form: TokenRequest, user_id: int) -> Token:
    with session_scope(state.sessions) as db:
        user = users.sign_in_succeeded(db, user_id)
        issued = auth_sessions.start(db, user, form.source, state.settings.auth)
    return _person_token(state, user, issued)


def _person_token(state: AppState, user: User, issued: auth_sessions.IssuedSession) -> Token:
    ttl_s = state.settings.token_ttl_s
    return Token(
        access_token=issue_token(user.id, user.role, state.signing_key, ttl_s, session_id=issued.session_id),
        expires_in=ttl_s,
        role=user.role,
        refresh_token=issued.refresh_token,
        refresh_expires_in=int((issued.refresh_expires_at - utcnow()).total_seconds()),
    )


def _refresh(state: AppState, form: TokenRequest) -> Token:
    if not form.refresh_token:
        raise InvalidGrant("give refresh_token (grant_type=refresh_token)", code="invalid_request", status_code=400)
    session_id = form.refresh_token.partition(".")[0][:32]
    _throttled(state, form, f"session:{session_id}")
    with state.sessions() as db:
        try:
            user, issued = auth_sessions.refresh(db, form.refresh_token, state.settings.auth)
        except InvalidGrant as e:
            db.rollback()
            detail = {"source": form.source[:64], "reason": e.message}
            audit.record(db, None, "refresh_failed", "auth_session", session_id, detail, username="anonymous")
            db.commit()
            state.principals.invalidate_session(session_id)  # a replay just ended it
            raise
    return _person_token(state, user, issued)


def _client_credentials(state: AppState, form: TokenRequest) -> Token:
    if not form.client_id or not form.client_secret:
        raise InvalidGrant(
            "give client_id and client_secret (grant_type=client_credentials)", code="invalid_client", status_code=401
        )
    _throttled(state, form, f"client:{form.client_id}")
    with state.sessions() as db:
        try:
            client = clients.authenticate(db, form.client_id, form.client_secret)
            scopes = clients.granted_scopes(client, form.scope or None)
        except InvalidGrant as e:
            db.rollback()
            detail = {"client_id": form.client_id[:64], "source": form.source[:64], "reason": e.message}
            audit.record(
                db, None, "client_auth_failed", "client", None, detail, username=f"client:{form.client_id}"[:64]
            )
            db.commit()
            state.throttle.failed(f"client:{form.client_id}")
            raise
        user = db.get(User, client.user_id)
        assert user is not None  # checked by authenticate
        client.last_used_at = utcnow()
        audit.record(db, user, "client_token", "client", client.id, {"scopes": sorted(scopes)})
        db.commit()
        return _client_token(state, client, user, scopes)


def _client_token(state: AppState, client: OAuthClient, user: User, scopes: frozenset[str]) -> Token:
    ttl_s = state.settings.auth.client_token_ttl_s
    token = issue_token(user.id, user.role, state.signing_key, ttl_s, client_id=client.id, scopes=scopes)
    return Token(access_token=token, expires_in=ttl_s, role=user.role, scope=" ".join(sorted(scopes)))
