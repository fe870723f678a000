"""Dependencies as type aliases: ``SessionDep``, ``CurrentUser`` and one alias per permission.

Who may do what (the issue's rules): integration clients create/read patients and read reports, never start or
stop a robot; technicians manage robots, presets, demonstrations and gain models, and see no patient records;
clinicians run scans; admins do everything and alone manage users and read the audit trail.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Annotated

from fastapi import Depends, Path, Query, Request
from fastapi.security import OAuth2PasswordBearer
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend.api.state import AppState
from backend.db.tables import Role, User
from backend.errors import Forbidden, Unauthorized
from backend.schemas.common import MAX_ID
from backend.security import TokenClaims, read_token
from backend.services.refusals import USER_KEY

A, C, T, I = Role.admin, Role.clinician, Role.technician, Role.integration

oauth2 = OAuth2PasswordBearer(tokenUrl="/api/v1/auth/token", auto_error=False)


# Dependencies that do no I/O are ``async def``: FastAPI runs a sync dependency in the thread pool, and each
# such hop costs a thread-pool slot and a queueing delay under load. Only the database lookups run there.


async def get_state(request: Request) -> AppState:
    return request.app.state.sonospine  # type: ignore[no-any-return]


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


async def get_claims(state: StateDep, token: Annotated[str | None, Depends(oauth2)]) -> TokenClaims:
    if not token:
        raise Unauthorized("sign in first: send 'Authorization: Bearer <token>' (POST /api/v1/auth/token)")
    return read_token(token, state.signing_key)


ClaimsDep = Annotated[TokenClaims, Depends(get_claims)]


def _load_user(state: AppState, user_id: int) -> User | None:
    # Its own short session: the connection goes back to the pool at once, not when the request ends (holding it
    # while the request waits for its handler's thread-pool slot lets queued requests take every connection
    # while the running ones wait for one — a deadlock under load). expire_on_commit=False keeps it loaded.
    with state.sessions() as db:
        user = db.get(User, user_id)
    if user is not None:
        state.users.put(user)
    return user


async def get_user(request: Request, state: StateDep, claims: ClaimsDep) -> User:
    user = state.users.get(claims.user_id) or await run_in_threadpool(_load_user, state, claims.user_id)
    if user is None or not user.is_active:
        raise Unauthorized("this account no longer exists or is deactivated; ask an administrator")
    setattr(request.state, USER_KEY, user)  # for the audit of a refusal (backend.services.refusals)
    return user


CurrentUser = Annotated[User, Depends(get_user)]


def allow(*roles: Role) -> Callable[[User], Awaitable[User]]:
    async def check(user: CurrentUser) -> User:
        if user.role not in roles:
            allowed = ", ".join(r.value for r in roles)
            raise Forbidden(f"role {user.role.value!r} may not do this; allowed roles: {allowed}")
        return user

    return check


def allow_claims(*roles: Role) -> Callable[[TokenClaims], Awaitable[TokenClaims]]:
    """Role check from the token alone, without the database (for the robot stop, which must never wait)."""

    async def check(claims: ClaimsDep) -> TokenClaims:
        if claims.role not in roles:
            raise Forbidden(
                f"role {claims.role.value!r} may not stop robots; allowed roles: admin, clinician, technician"
            )
        return claims

    return check


AnyUser = CurrentUser
AdminOnly = Annotated[User, Depends(allow(A))]
PatientReader = Annotated[User, Depends(allow(A, C, I))]
PatientCreator = Annotated[User, Depends(allow(A, C, I))]
PatientEditor = Annotated[User, Depends(allow(A, C))]
DemographicsEditor = Annotated[User, Depends(allow(A, C, I))]  # hospital systems keep demographics current (ADT)
PresetReader = Annotated[User, Depends(allow(A, C, T))]
PresetEditor = Annotated[User, Depends(allow(A, T))]
RobotReader = Annotated[User, Depends(allow(A, C, T))]
RobotEditor = Annotated[User, Depends(allow(A, T))]
RobotStopper = Annotated[TokenClaims, Depends(allow_claims(A, C, T))]
RobotAcknowledger = Annotated[User, Depends(allow(A, C, T))]  # whoever may stop a robot may release its stop
Teacher = Annotated[User, Depends(allow(A, T))]
GainReader = Annotated[User, Depends(allow(A, C, T))]
GainEditor = Annotated[User, Depends(allow(A, T))]
ScanReader = Annotated[User, Depends(allow(A, C, I))]
ScanOperator = Annotated[User, Depends(allow(A, C))]
ReportReader = Annotated[User, Depends(allow(A, C, I))]

IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
Limit = Annotated[int, Query(ge=1, le=500)]
Offset = Annotated[int, Query(ge=0, le=1_000_000)]
