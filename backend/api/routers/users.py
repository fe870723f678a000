from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import AdminOnly, IdPath, Limit, Offset, SessionDep, StateDep
from backend.schemas.common import Page
from backend.schemas.users import UserCreate, UserPublic, UserUpdate
from backend.services import users

router = APIRouter(prefix="/users", tags=["users"])


@router.get("", response_model=Page[UserPublic])
def list_users(db: SessionDep, _: AdminOnly, limit: Limit = 100, offset: Offset = 0) -> Page[UserPublic]:
    return users.list_users(db, limit=limit, offset=offset)


@router.post("", response_model=UserPublic, status_code=201)
def create_user(body: UserCreate, db: SessionDep, by: AdminOnly) -> UserPublic:
    return UserPublic.model_validate(users.create(db, body, by))


@router.get("/{user_id}", response_model=UserPublic)
def get_user(user_id: IdPath, db: SessionDep, _: AdminOnly) -> UserPublic:
    return UserPublic.model_validate(users.get(db, user_id))


@router.patch("/{user_id}", response_model=UserPublic)
def update_user(user_id: IdPath, body: UserUpdate, db: SessionDep, by: AdminOnly, state: StateDep) -> UserPublic:
    updated = users.update(db, user_id, body, by)
    state.users.invalidate(user_id)  # a new role or a deactivation applies to the very next request
    return UserPublic.model_validate(updated)
