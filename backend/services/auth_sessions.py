"""Sign-in sessions of people: started by a password, renewed by rotating refresh tokens, ended by revocation.

- A session lasts at most ``session_max_s`` from the sign-in and ends earlier when its refresh token goes unused
  for ``session_idle_s``. Each refresh returns a new refresh token and retires the old one.
- A retired refresh token presented again means two parties hold the session's tokens (one of them stole it):
  the session is revoked and the event audited; both must sign in again (OAuth 2.0 Security BCP, §4.14.2).
- Logout revokes the session; a password change and a deactivation revoke every session of the account. Access
  tokens name their session, so they stop working at the next request (``backend.services.principals``).
"""

from __future__ import annotations

import datetime as dt
import secrets
from dataclasses import dataclass

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.tables import AuthSession, User
from backend.errors import InvalidGrant
from backend.security import digest_matches, new_secret, secret_digest
from backend.services import audit
from backend.settings import AuthSettings


@dataclass(frozen=True)
class IssuedSession:
    session_id: str
    refresh_token: str  # "<session id>.<secret>"; shown once
    refresh_expires_at: dt.datetime


def _refresh_token(session_id: str) -> tuple[str, str]:
    secret = new_secret()
    return f"{session_id}.{secret}", secret_digest(secret)


def _idle_expiry(now: dt.datetime, session: AuthSession, settings: AuthSettings) -> dt.datetime:
    return min(now + dt.timedelta(seconds=settings.session_idle_s), session.expires_at)


def start(db: Session, user: User, source: str, settings: AuthSettings) -> IssuedSession:
    """A new session for ``user`` (added to the caller's transaction)."""
    now = utcnow()
    session_id = secrets.token_urlsafe(12)
    token, digest = _refresh_token(session_id)
    session = AuthSession(
        id=session_id,
        user_id=user.id,
        created_at=now,
        refreshed_at=now,
        expires_at=now + dt.timedelta(seconds=settings.session_max_s),
        idle_expires_at=now,  # set below, once expires_at is known
        refresh_hash=digest,
        source=source[:64],
    )
    session.idle_expires_at = _idle_expiry(now, session, settings)
    db.add(session)
    return IssuedSession(session_id, token, session.idle_expires_at)


def refresh(db: Session, refresh_token: str, settings: AuthSettings) -> tuple[User, IssuedSession]:
    """Rotate a refresh token: the new one and the session's account. ``InvalidGrant`` (audited) when it fails."""
    session_id, _, secret = refresh_token.partition(".")
    session = db.get(AuthSession, session_id) if session_id and secret else None
    if session is None:
        raise InvalidGrant("the refresh token is not valid; sign in again")
    user = db.get(User, session.user_id)
    now = utcnow()
    if digest_matches(secret, session.previous_refresh_hash) and session.revoked_at is None:
        _revoke(session, now, "refresh token used twice")
        audit.record(db, user, "refresh_reuse", "auth_session", session.id, {"source": session.source})
        db.commit()
        raise InvalidGrant(
            "this refresh token was already used, so another party may hold this session: it is ended; sign in again"
        )
    if not digest_matches(secret, session.refresh_hash):
        raise InvalidGrant("the refresh token is not valid; sign in again")
    if session.revoked_at is not None:
        raise InvalidGrant(f"this sign-in session was ended ({session.revoked_reason}); sign in again")
    if session.idle_expires_at <= now or session.expires_at <= now:
        raise InvalidGrant("this sign-in session has expired; sign in again")
    if user is None or not user.is_active:
        raise InvalidGrant("this account no longer exists or is deactivated; ask an administrator")
    token, digest = _refresh_token(session.id)
    session.previous_refresh_hash, session.refresh_hash = session.refresh_hash, digest
    session.refreshed_at = now
    session.idle_expires_at = _idle_expiry(now, session, settings)
    db.commit()
    return user, IssuedSession(session.id, token, session.idle_expires_at)


def _revoke(session: AuthSession, now: dt.datetime, reason: str) -> None:
    if session.revoked_at is None:
        session.revoked_at, session.revoked_reason = now, reason[:128]


def revoke(db: Session, session_id: str, reason: str) -> None:
    """End one session (added to the caller's transaction)."""
    session = db.get(AuthSession, session_id)
    if session is not None:
        _revoke(session, utcnow(), reason)


def revoke_all(db: Session, user_id: int, reason: str) -> int:
    """End every open session of an account (added to the caller's transaction); how many were open."""
    result = db.execute(
        update(AuthSession)
        .where(AuthSession.user_id == user_id, AuthSession.revoked_at.is_(None))
        .values(revoked_at=utcnow(), revoked_reason=reason[:128])
    )
    return int(result.rowcount or 0)  # type: ignore[attr-defined]


def open_sessions(db: Session, user_id: int) -> list[AuthSession]:
    now = utcnow()
    return list(
        db.scalars(
            select(AuthSession)
            .where(AuthSession.user_id == user_id, AuthSession.revoked_at.is_(None), AuthSession.expires_at > now)
            .order_by(AuthSession.created_at)
        )
    )
