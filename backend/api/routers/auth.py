"""Signing in and out: the OAuth 2.0 token endpoint (password, refresh token, client credentials), logout,
the WebSocket ticket, a person's own password, and the first-admin set-up."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, Request, Response
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, PrincipalDep, SessionDep, StateDep
from backend.api.state import AppState
from backend.db.engine import session_scope
from backend.db.tables import User
from backend.errors import Conflict, Unauthorized
from backend.schemas.users import AdminSetup, PasswordChange, SessionsEnded, SetupStatus, Token, UserPublic, WsTicket
from backend.services import audit, auth_sessions, sign_in, users

router = APIRouter(tags=["auth"])

TOKEN_RESPONSES: dict[int | str, dict[str, Any]] = {
    423: {"description": "the account is locked after repeated failed sign-ins; an administrator unlocks it"},
    429: {
        "description": "too many attempts from this address or on this user name, or every password-hashing slot "
        "is taken (code sign_in_busy); see Retry-After"
    },
}
FormField = Annotated[str, Form(max_length=4096)]


def source_of(request: Request) -> str:
    """The client's address (behind a reverse proxy, uvicorn's --forwarded-allow-ips makes it the real one)."""
    return request.client.host if request.client else "unknown"


@router.post("/auth/token", response_model=Token, responses=TOKEN_RESPONSES)
async def token(
    request: Request,
    state: StateDep,
    grant_type: Annotated[
        str, Form(max_length=64, description="password (the default) | refresh_token | client_credentials")
    ] = "password",
    username: FormField = "",
    password: FormField = "",
    refresh_token: FormField = "",
    client_id: FormField = "",
    client_secret: FormField = "",
    scope: FormField = "",
) -> Token:
    """OAuth 2.0 token endpoint (form-encoded). People sign in with ``grant_type=password`` and get a short-lived
    access token and a refresh token (renew with ``grant_type=refresh_token``; each refresh token works once).
    Hospital systems use ``grant_type=client_credentials`` with the ``client_id`` and ``client_secret`` an admin
    gave them, and get a token limited to their scopes. Attempts are throttled per address and per user name
    (429 with ``Retry-After``); repeated failures lock the account (423) until an admin unlocks it."""
    form = sign_in.TokenRequest(
        grant_type=grant_type,
        source=source_of(request),
        username=username,
        password=password,
        refresh_token=refresh_token,
        client_id=client_id,
        client_secret=client_secret,
        scope=scope,
    )
    return await sign_in.exchange(state, form)


@router.post("/auth/logout", status_code=204)
def logout(principal: PrincipalDep, state: StateDep) -> Response:
    """End this sign-in session: its access and refresh tokens stop working at once."""
    session_id = principal.claims.session_id
    if session_id is None:
        raise Conflict("a machine client has no session to end; its tokens expire by themselves")
    with session_scope(state.sessions) as db:
        auth_sessions.revoke(db, session_id, "signed out")
        audit.record(db, principal.user, "logout", "auth_session", session_id)
    state.principals.invalidate_session(session_id)
    return Response(status_code=204)


@router.post("/auth/ws-ticket", response_model=WsTicket)
async def ws_ticket(principal: PrincipalDep, state: StateDep) -> WsTicket:
    """A single-use ticket for opening one WebSocket (``?ticket=…``) within a few seconds: browsers cannot send
    the bearer token on a WebSocket, and tokens never go into URLs."""
    ticket = state.tickets.issue(principal.claims)
    return WsTicket(ticket=ticket.ticket, expires_in=ticket.expires_in_s)


@router.post("/auth/password", response_model=SessionsEnded)
async def change_password(body: PasswordChange, principal: PrincipalDep, state: StateDep) -> SessionsEnded:
    """Change your own password (give the current one). Every session of the account ends: sign in again."""
    if principal.is_client:
        raise Conflict("a machine client has no password; an admin rotates its secret")
    user = principal.user
    if not await state.hasher.verify(user.password_hash, body.current_password):
        await run_in_threadpool(_audit_wrong_current, state, user)
        raise Unauthorized("current_password is wrong; nothing was changed")
    ended = await run_in_threadpool(_change, state, user, body.new_password)
    return SessionsEnded(sessions_ended=ended)


def _audit_wrong_current(state: AppState, user: User) -> None:
    with session_scope(state.sessions) as db:
        audit.record(db, user, "change_password_refused", "user", user.id, {"reason": "wrong current password"})


def _change(state: AppState, user: User, new_password: str) -> int:
    with state.sessions() as db:
        ended = users.change_own_password(db, user, new_password, state.password_policy)
    state.principals.invalidate_user(user.id)
    return ended


@router.get("/auth/me", response_model=UserPublic)
def me(user: CurrentUser) -> UserPublic:
    return UserPublic.model_validate(user)


@router.get("/setup", response_model=SetupStatus)
def setup_status(db: SessionDep) -> SetupStatus:
    """Whether the first admin still has to be created (a fresh database has no users and no default password)."""
    if users.count(db, people_only=True) == 0:
        return SetupStatus(
            needs_admin=True,
            message="no users yet: create the first admin with POST /api/v1/setup/admin and the setup token "
            "`sonospine serve` printed, or run `sonospine users create-admin`",
        )
    return SetupStatus(needs_admin=False, message="set up; sign in")


@router.post("/setup/admin", response_model=UserPublic, status_code=201)
def create_first_admin(body: AdminSetup, db: SessionDep, state: StateDep) -> UserPublic:
    return UserPublic.model_validate(users.create_first_admin(db, body, state.setup_token, state.password_policy))
