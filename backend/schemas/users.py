from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import StringConstraints

from backend.db.tables import Role
from backend.schemas.common import Name128, PublicSchema, Schema
from backend.security import MIN_PASSWORD_LENGTH

Username = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_.@-]{3,64}$")]
Password = Annotated[str, StringConstraints(min_length=MIN_PASSWORD_LENGTH, max_length=256)]


class UserCreate(Schema):
    username: Username
    password: Password
    full_name: Name128 = "—"
    role: Role


class UserUpdate(Schema):
    full_name: Name128 | None = None
    role: Role | None = None
    password: Password | None = None
    is_active: bool | None = None


class UserPublic(PublicSchema):
    id: int
    username: str
    full_name: str
    role: Role
    is_active: bool
    created_at: dt.datetime


class Token(PublicSchema):
    access_token: str
    token_type: str = "bearer"
    expires_in: int  # [s]
    role: Role


class SetupStatus(PublicSchema):
    needs_admin: bool
    message: str


class AdminSetup(Schema):
    setup_token: Annotated[str, StringConstraints(min_length=1, max_length=256)]
    username: Username
    password: Password
    full_name: Name128 = "Administrator"
