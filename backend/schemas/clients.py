"""Machine clients (OAuth 2.0 client credentials) and the scopes their tokens may carry."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal

from pydantic import Field

from backend.schemas.common import Id, Name128, PublicSchema, Schema

# What a hospital system's token may do; each permission of the API that integration accounts have names one.
Scope = Literal["patients:read", "patients:write", "reports:read"]
SCOPES: tuple[str, ...] = ("patients:read", "patients:write", "reports:read")
Scopes = Annotated[list[Scope], Field(min_length=1, max_length=len(SCOPES))]


class ClientCreate(Schema):
    name: Name128
    user_id: Id = Field(description="the integration account the client acts as (audit entries name it)")
    scopes: Scopes


class ClientUpdate(Schema):
    name: Name128 | None = None
    scopes: Scopes | None = None
    is_active: bool | None = Field(None, description="false: the client's tokens stop working at once")


class ClientRotate(Schema):
    previous_valid_s: Annotated[int, Field(ge=0, le=30 * 86_400)] | None = Field(
        None, description="how long the previous secret keeps working (default: the client_secret_grace_s setting)"
    )


class ClientPublic(PublicSchema):
    id: int
    client_id: str
    name: str
    user_id: int
    scopes: list[str]
    is_active: bool
    secret_created_at: dt.datetime
    previous_secret_expires_at: dt.datetime | None
    created_at: dt.datetime
    last_used_at: dt.datetime | None


class ClientSecret(PublicSchema):
    """A client with its secret: shown once, now; only its hash is kept."""

    client: ClientPublic
    client_secret: str
