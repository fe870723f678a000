"""Sign-in sessions of people (refresh tokens) and machine clients (OAuth2 client credentials)."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import JSON, ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow


class AuthSession(Base):
    """One sign-in of a person: its access tokens name it (``sid``), its refresh token renews them.

    The refresh token is ``<id>.<secret>``; only the secret's SHA-256 is kept, and the previous one, so that a
    refresh token presented a second time (a copy in someone else's hands) revokes the whole session.
    """

    __tablename__ = "auth_sessions"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    refreshed_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    idle_expires_at: Mapped[dt.datetime]  # the refresh token's expiry: refreshed_at + session_idle_s
    expires_at: Mapped[dt.datetime]  # the session's end, whatever the refreshes: created_at + session_max_s
    refresh_hash: Mapped[str] = mapped_column(String(64))
    previous_refresh_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    source: Mapped[str] = mapped_column(String(64), default="")  # the address it signed in from
    revoked_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    revoked_reason: Mapped[str | None] = mapped_column(String(128), default=None)


class OAuthClient(Base):
    """A hospital system that signs in with the client-credentials grant, acting as an integration account and
    limited to its scopes. Only the secrets' SHA-256 is kept; after a rotation the previous secret works until
    ``previous_secret_expires_at``."""

    __tablename__ = "oauth_clients"

    id: Mapped[int] = mapped_column(primary_key=True)
    client_id: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(128))
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    scopes: Mapped[list[str]] = mapped_column(JSON, default=list)
    secret_hash: Mapped[str] = mapped_column(String(64))
    secret_created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    previous_secret_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    previous_secret_expires_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    is_active: Mapped[bool] = mapped_column(default=True)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    last_used_at: Mapped[dt.datetime | None] = mapped_column(default=None)
