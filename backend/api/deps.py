"""Dependencies as type aliases: ``SessionDep``, ``CurrentUser`` and one alias per permission.

Who may do what (the issue's rules): integration clients create/read patients and read reports, never start or
stop a robot; technicians manage robots, presets, demonstrations and gain models, and see no patient records;
clinicians run scans; admins do everything and alone manage users and read the audit trail.

Authentication is the same for every route, HTTP and WebSocket alike: a bearer token in the ``Authorization``
header, or for a WebSocket a single-use ticket (``?ticket=``, from ``POST /api/v1/auth/ws-ticket``), because a
browser cannot set headers on a WebSocket and a token must never be put in a URL. A machine client's token
additionally carries scopes; each permission below names the scope a client needs for it.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Annotated

from fastapi import Depends, Path, Query
from fastapi.security import OAuth2PasswordBearer
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from backend.api.state import AppState
from backend.db.tables import Role, User
from backend.errors import Forbidden, Unauthorized
from backend.schemas.common import MAX_ID
from backend.security import TokenClaims, read_token
from backend.services.principals import Principal
from backend.services.refusals import CLIENT_KEY, USER_KEY
from backend.services.robots import ROBOT_EDITORS

A, C, T, I = Role.admin, Role.clinician, Role.technician, Role.integration


class _Bearer(OAuth2PasswordBearer):
    """The OAuth2 bearer scheme of the OpenAPI document, read from HTTP requests and WebSocket handshakes alike."""

    async def __call__(self, connection: HTTPConnection) -> str | None:
        scheme, _, token = connection.headers.get("authorization", "").partition(" ")
        return (token.strip() or None) if scheme.lower() == "bearer" else None


oauth2 = _Bearer(tokenUrl="/api/v1/auth/token", auto_error=False)


# Dependencies that do no I/O are ``async def``: FastAPI runs a sync dependency in the thread pool, and each
# such hop costs a thread-pool slot and a queueing delay under load. Only the database lookups run there.


async def get_state(connection: HTTPConnection) -> AppState:
    state: AppState = connection.app.state.sonospine
    return state


StateDep = Annotated[AppState, Depends(get_state)]


async def get_db(state: StateDep) -> AsyncIterator[Session]:
    # An async generator on purpose: its clean-up (returning the connection to the pool) then runs on the event
    # loop. A sync generator's clean-up needs a thread-pool slot, and with every slot taken by requests waiting
    # for a connection, the connections would never come back (a deadlock under load).
    db = state.sessions()
    try:
        yield db
    finally:
        db.close()


SessionDep = Annotated[Session, Depends(get_db)]


async def get_claims(
    connection: HTTPConnection, state: StateDep, token: Annotated[str | None, Depends(oauth2)]
) -> TokenClaims:
    """The bearer token's claims; for a WebSocket also a ``?ticket=``. A token in the URL is refused."""
    if token:
        return read_token(token, state.signing_key)
    if connection.scope["type"] == "websocket":
        if "token" in connection.query_params:
            raise Unauthorized(
                "tokens are not accepted in URLs; get a ticket (POST /api/v1/auth/ws-ticket) and pass ?ticket=…"
            )
        ticket = connection.query_params.get("ticket")
        if ticket:
            return state.tickets.redeem(ticket)
        raise Unauthorized("sign in first: pass ?ticket=… (POST /api/v1/auth/ws-ticket) or a bearer token")
    raise Unauthorized("sign in first: send 'Authorization: Bearer <token>' (POST /api/v1/auth/token)")


ClaimsDep = Annotated[TokenClaims, Depends(get_claims)]


async def get_principal(state: StateDep, claims: ClaimsDep) -> Principal:
    """The account and the check that its session (or client) still holds: from memory, else the database."""
    principal = state.principals.cached(claims)
    if principal is None:
        principal = await run_in_threadpool(state.principals.load, state.sessions, claims)
    return principal


PrincipalDep = Annotated[Principal, Depends(get_principal)]


def remember_caller(connection: HTTPConnection, principal: Principal) -> None:
    """Leave the caller on the request, for the audit of a refusal (backend.services.refusals)."""
    setattr(connection.state, USER_KEY, principal.user)
    if principal.claims.client_id is not None:
        setattr(connection.state, CLIENT_KEY, principal.claims.client_id)


async def get_user(connection: HTTPConnection, principal: PrincipalDep) -> User:
    remember_caller(connection, principal)
    return principal.user


CurrentUser = Annotated[User, Depends(get_user)]


def _refuse(state: AppState, principal: Principal, message: str, connection: HTTPConnection) -> Forbidden:
    """A refused request; the error handlers audit it (backend.services.refusals), with the client if any."""
    if principal.claims.client_id is not None:
        message = f"{message} (client {principal.claims.client_id})"
    return Forbidden(message)


def allow(*roles: Role, scope: str | None = None) -> Callable[..., Awaitable[User]]:
    """The permission: one of ``roles``, and for a machine client's token ``scope`` among its scopes."""

    async def check(principal: PrincipalDep, state: StateDep, connection: HTTPConnection) -> User:
        user = principal.user
        remember_caller(connection, principal)
        if user.role not in roles:
            allowed = ", ".join(r.value for r in roles)
            raise _refuse(
                state, principal, f"role {user.role.value!r} may not do this; allowed roles: {allowed}", connection
            )
        if principal.is_client and (scope is None or scope not in principal.scopes):
            granted = " ".join(sorted(principal.scopes)) or "(none)"
            needed = f"scope {scope!r}" if scope else "a person's sign-in (no client scope covers it)"
            raise _refuse(
                state,
                principal,
                f"this client's token (role {user.role.value!r}) has scopes {granted}; this needs {needed}",
                connection,
            )
        return user

    return check


def allow_claims(*roles: Role) -> Callable[[TokenClaims], Awaitable[TokenClaims]]:
    """Role check from the token alone, without the database (for the robot stop, which must never wait).

    A stop is the safe direction: it is accepted from any validly signed, unexpired token of an allowed role,
    also one whose session was revoked a moment ago."""

    async def check(claims: ClaimsDep) -> TokenClaims:
        if claims.role not in roles:
            raise Forbidden(
                f"role {claims.role.value!r} may not stop robots; allowed roles: admin, clinician, technician"
            )
        if claims.client_id is not None:
            raise Forbidden("machine clients may not stop robots; allowed roles: admin, clinician, technician")
        return claims

    return check


AnyUser = CurrentUser
AdminOnly = Annotated[User, Depends(allow(A))]
PatientReader = Annotated[User, Depends(allow(A, C, I, scope="patients:read"))]
PatientCreator = Annotated[User, Depends(allow(A, C, I, scope="patients:write"))]
PatientEditor = Annotated[User, Depends(allow(A, C, scope="patients:write"))]
DemographicsEditor = Annotated[User, Depends(allow(A, C, I, scope="patients:write"))]  # hospital systems (ADT)
PresetReader = Annotated[User, Depends(allow(A, C, T))]
PresetEditor = Annotated[User, Depends(allow(A, T))]
RobotReader = Annotated[User, Depends(allow(A, C, T))]
RobotEditor = Annotated[User, Depends(allow(*ROBOT_EDITORS))]
RobotStopper = Annotated[TokenClaims, Depends(allow_claims(A, C, T))]
RobotAcknowledger = Annotated[User, Depends(allow(A, C, T))]  # whoever may stop a robot may release its stop
Teacher = Annotated[User, Depends(allow(A, T))]
GainReader = Annotated[User, Depends(allow(A, C, T))]
GainEditor = Annotated[User, Depends(allow(A, T))]
ScanReader = Annotated[User, Depends(allow(A, C, I, scope="reports:read"))]
ScanOperator = Annotated[User, Depends(allow(A, C))]
ReportReader = Annotated[User, Depends(allow(A, C, I, scope="reports:read"))]
LiveWatcher = Annotated[User, Depends(allow(A, C))]  # live telemetry of a scan (WebSocket)
SceneViewer = Annotated[User, Depends(allow(A, C, T))]  # the shared 3D scene (WebSocket)

IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
Limit = Annotated[int, Query(ge=1, le=500)]
Offset = Annotated[int, Query(ge=0, le=1_000_000)]
