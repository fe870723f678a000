from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import AdminOnly, IdPath, Limit, Offset, SessionDep, StateDep
from backend.schemas.common import Page
from backend.schemas.users import SessionsEnded, UserCreate, UserPublic, UserUpdate
from backend.services import users

router = APIRouter(prefix="/users", tags=["users"])


@router.get("", response_model=Page[UserPublic])
def list_users(db: SessionDep, _: AdminOnly, limit: Limit = 100, offset: Offset = 0) -> Page[UserPublic]:
    return users.list_users(db, limit=limit, offset=offset)


@router.post("", response_model=UserPublic, status_code=201)
def create_user(body: UserCreate, db: SessionDep, by: AdminOnly, state: StateDep) -> UserPublic:
    """A new account. The password needs 12 characters and must not be easy to guess (zxcvbn strength ≥ 3)."""
    return UserPublic.model_validate(users.create(db, body, by, state.password_policy))


@router.get("/{user_id}", response_model=UserPublic)
def get_user(user_id: IdPath, db: SessionDep, _: AdminOnly) -> UserPublic:
    return UserPublic.model_validate(users.get(db, user_id))


@router.patch("/{user_id}", response_model=UserPublic)
def update_user(user_id: IdPath, body: UserUpdate, db: SessionDep, by: AdminOnly, state: StateDep) -> UserPublic:
    """A new name, role, password or state. A new password or a deactivation ends the account's sessions."""
    result = users.update(db, user_id, body, by, state.password_policy)
    state.principals.invalidate_user(user_id)  # a new role or a deactivation applies to the very next request
    return UserPublic.model_validate(result.user)


@router.post("/{user_id}/unlock", response_model=UserPublic)
def unlock_user(user_id: IdPath, db: SessionDep, by: AdminOnly, state: StateDep) -> UserPublic:
    """Clear a lockout after repeated failed sign-ins (409 if the account is not locked)."""
    user = users.unlock(db, user_id, by)
    state.throttle.clear_account(user.username)
    return UserPublic.model_validate(user)


@router.post("/{user_id}/revoke-sessions", response_model=SessionsEnded)
def revoke_sessions(user_id: IdPath, db: SessionDep, by: AdminOnly, state: StateDep) -> SessionsEnded:
    """End every sign-in session of the account now (e.g. a lost device); it signs in again."""
    ended = users.revoke_sessions(db, user_id, by)
    state.principals.invalidate_user(user_id)
    return SessionsEnded(sessions_ended=ended)
