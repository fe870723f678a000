from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import Field, StringConstraints

from backend.db.tables import Role
from backend.schemas.common import Name128, PublicSchema, Schema
from backend.services.password_policy import MAX_LENGTH as MAX_PASSWORD_LENGTH

Username = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_.@-]{3,64}$")]
# Length and strength are the password policy's (backend.services.password_policy): its refusals are audited.
Password = Annotated[str, StringConstraints(min_length=1, max_length=MAX_PASSWORD_LENGTH)]


class UserCreate(Schema):
    username: Username
    password: Password
    full_name: Name128 = "—"
    role: Role


class UserUpdate(Schema):
    full_name: Name128 | None = None
    role: Role | None = None
    password: Password | None = Field(None, description="a new password; ends every sign-in session of the account")
    is_active: bool | None = Field(None, description="false ends every sign-in session of the account")


class UserPublic(PublicSchema):
    id: int
    username: str
    full_name: str
    role: Role
    is_active: bool
    created_at: dt.datetime
    failed_logins: int = 0
    locked_at: dt.datetime | None = None
    password_changed_at: dt.datetime | None = None


class Token(PublicSchema):
    """An OAuth 2.0 token response (RFC 6749 §5.1)."""

    access_token: str
    token_type: str = "bearer"
    expires_in: int  # [s]
    role: Role
    refresh_token: str | None = Field(None, description="people only: exchange it (grant_type=refresh_token) once")
    refresh_expires_in: int | None = Field(None, description="[s] the refresh token expires unused after this")
    scope: str | None = Field(None, description="machine clients: the scopes this token carries")


class PasswordChange(Schema):
    current_password: Password
    new_password: Password


class WsTicket(PublicSchema):
    ticket: str
    expires_in: int  # [s]; it works once


class SessionsEnded(PublicSchema):
    sessions_ended: int


class SetupStatus(PublicSchema):
    needs_admin: bool
    message: str


class AdminSetup(Schema):
    setup_token: Annotated[str, StringConstraints(min_length=1, max_length=256)]
    username: Username
    password: Password
    full_name: Name128 = "Administrator"
