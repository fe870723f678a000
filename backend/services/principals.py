"""Who is asking: the account behind an access token, and whether what the token belongs to still holds.

A person's token belongs to a sign-in session (revoked at logout, a password change, a deactivation or when its
refresh token is replayed); a machine client's token to the client (revoked by deactivating it). Each request
needs the account and that check, so both are remembered for ``ttl_s`` (2 s) per session or client, and a request
then needs no database round trip (and no thread-pool hop) to authenticate. Changes made through this server drop
the entries at once; a change made directly in the database (another process) takes effect within ``ttl_s``.
Entries hold detached ORM objects with every column loaded: read them, never add them to a session.
"""

from __future__ import annotations

import datetime as dt
import threading
import time
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from backend.db.tables import AuthSession, OAuthClient, User
from backend.errors import Unauthorized
from backend.security import TokenClaims


@dataclass(frozen=True)
class Principal:
    """The account a request acts as, with the claims of its token (its scopes, for a machine client)."""

    user: User
    claims: TokenClaims
    scopes: frozenset[str] = frozenset()  # a client's: the token's, less any the client has lost since

    @property
    def is_client(self) -> bool:
        return self.claims.client_id is not None


@dataclass(frozen=True)
class _Entry:
    loaded_at: float
    user: User | None
    refusal: str | None  # why the token's session or client no longer holds, or None
    client_scopes: frozenset[str] = frozenset()


class PrincipalCache:
    def __init__(self, ttl_s: float = 2.0) -> None:
        self.ttl_s = ttl_s
        self._lock = threading.Lock()
        self._entries: dict[tuple[str, str], _Entry] = {}

    @staticmethod
    def key(claims: TokenClaims) -> tuple[str, str]:
        return (
            ("client", str(claims.client_id)) if claims.client_id is not None else ("session", str(claims.session_id))
        )

    def cached(self, claims: TokenClaims) -> Principal | None:
        """The principal from memory, or None when it must be loaded; ``Unauthorized`` when it no longer holds."""
        with self._lock:
            entry = self._entries.get(self.key(claims))
        if entry is None or time.monotonic() - entry.loaded_at > self.ttl_s:
            return None
        return _principal(entry, claims)

    def load(self, sessions: sessionmaker[Session], claims: TokenClaims) -> Principal:
        """Read the account and the session or client (its own short database session), remember and check them."""
        with sessions() as db:
            user = db.get(User, claims.user_id)
            refusal = _refusal(db, claims, user)
            client = db.get(OAuthClient, claims.client_id) if claims.client_id is not None else None
            scopes = frozenset(client.scopes) if client is not None else frozenset()
        entry = _Entry(time.monotonic(), user, refusal, scopes)
        with self._lock:
            if len(self._entries) > 10_000:
                self._entries.clear()
            self._entries[self.key(claims)] = entry
        return _principal(entry, claims)

    def invalidate_session(self, session_id: str) -> None:
        with self._lock:
            self._entries.pop(("session", session_id), None)

    def invalidate_client(self, client_id: int) -> None:
        with self._lock:
            self._entries.pop(("client", str(client_id)), None)

    def invalidate_user(self, user_id: int | None = None) -> None:
        """Drop every entry of an account (a new role, a deactivation, a password change), or all of them."""
        with self._lock:
            if user_id is None:
                self._entries.clear()
                return
            for key in [k for k, e in self._entries.items() if e.user is not None and e.user.id == user_id]:
                del self._entries[key]


def _refusal(db: Session, claims: TokenClaims, user: User | None) -> str | None:
    now = dt.datetime.now(dt.UTC)
    if claims.session_id is not None:
        session = db.get(AuthSession, claims.session_id)
        if session is None or session.user_id != claims.user_id:
            return "this sign-in session does not exist; sign in again"
        if session.revoked_at is not None:
            return f"this sign-in session was ended ({session.revoked_reason or 'revoked'}); sign in again"
        if session.expires_at <= now:
            return "this sign-in session has ended (its maximum length); sign in again"
        return None
    client = db.get(OAuthClient, claims.client_id)
    if client is None or client.user_id != claims.user_id:
        return "this client does not exist"
    if not client.is_active:
        return f"client {client.client_id!r} is deactivated; ask an administrator"
    return None


def _principal(entry: _Entry, claims: TokenClaims) -> Principal:
    if entry.user is None or not entry.user.is_active:
        raise Unauthorized("this account no longer exists or is deactivated; ask an administrator")
    if entry.refusal is not None:
        raise Unauthorized(entry.refusal)
    return Principal(user=entry.user, claims=claims, scopes=claims.scopes & entry.client_scopes)
