from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from fastapi.security import OAuth2PasswordRequestForm

from backend.api.deps import CurrentUser, SessionDep, StateDep
from backend.schemas.users import AdminSetup, SetupStatus, Token, UserPublic
from backend.security import issue_token
from backend.services import users

router = APIRouter(tags=["auth"])


@router.post("/auth/token", response_model=Token)
def sign_in(form: Annotated[OAuth2PasswordRequestForm, Depends()], db: SessionDep, state: StateDep) -> Token:
    """Exchange user name and password for a short-lived bearer token (OAuth2 password flow)."""
    user = users.authenticate(db, form.username, form.password)
    ttl_s = state.settings.token_ttl_s
    return Token(
        access_token=issue_token(user.id, user.role, state.signing_key, ttl_s), expires_in=ttl_s, role=user.role
    )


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
    return UserPublic.model_validate(users.create_first_admin(db, body, state.setup_token))
