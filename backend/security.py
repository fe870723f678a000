"""Credentials: passwords (argon2id), access tokens (short-lived HS256 JWTs), refresh tokens and client secrets.

An access token names its holder (``sub``), the role it was issued for (the database's role still decides), and
what it can be revoked by: a person's sign-in session (``sid``) or a machine client (``cid``, with its ``scope``).
Refresh tokens and client secrets are random; only their SHA-256 is stored. (They carry 256 bits of entropy, so a
fast hash is enough; argon2's slowness is for the low entropy of passwords.)
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import hmac
import secrets
from dataclasses import dataclass

import jwt
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

from backend.db.tables import Role
from backend.errors import Unauthorized

NO_PASSWORD = "!"  # the hash of an account that cannot sign in (not an argon2 hash, so nothing verifies)
_ALGORITHM = "HS256"
_AUDIENCE = "sonospine"
_hasher = PasswordHasher()  # argon2id with the library's RFC 9106 "low memory" profile


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


# Verifying against this keeps the time of a login with an unknown user name the same as a wrong password.
DUMMY_HASH = hash_password("not-a-real-password-0")


def new_secret() -> str:
    """A random secret for a refresh token, a client secret or a WebSocket ticket (256 bits, URL-safe)."""
    return secrets.token_urlsafe(32)


def secret_digest(secret: str) -> str:
    """What is stored of a random secret: its SHA-256, hex."""
    return hashlib.sha256(secret.encode()).hexdigest()


def digest_matches(secret: str, digest: str | None) -> bool:
    return digest is not None and hmac.compare_digest(secret_digest(secret), digest)


@dataclass(frozen=True)
class TokenClaims:
    user_id: int
    role: Role
    expires_at: dt.datetime
    session_id: str | None = None  # a person's sign-in session (revoked at logout, password change, deactivation)
    client_id: int | None = None  # a machine client (revoked by deactivating the client)
    scopes: frozenset[str] = frozenset()  # what a machine client's token may do; people's tokens have none


def issue_token(
    user_id: int,
    role: Role,
    key: str,
    ttl_s: int,
    now: dt.datetime | None = None,
    *,
    session_id: str | None = None,
    client_id: int | None = None,
    scopes: frozenset[str] | set[str] = frozenset(),
) -> str:
    if (session_id is None) == (client_id is None):
        raise ValueError("an access token belongs to exactly one sign-in session or one machine client")
    now = now or dt.datetime.now(dt.UTC)
    claims: dict[str, object] = {
        "sub": str(user_id),
        "role": role.value,
        "aud": _AUDIENCE,
        "iat": int(now.timestamp()),
        "exp": int((now + dt.timedelta(seconds=ttl_s)).timestamp()),
        "jti": secrets.token_hex(8),
    }
    if session_id is not None:
        claims["sid"] = session_id
    else:
        claims["cid"] = client_id
        claims["scope"] = " ".join(sorted(scopes))
    return jwt.encode(claims, key, algorithm=_ALGORITHM)


def read_token(token: str, key: str) -> TokenClaims:
    claims = _verified_claims(token, key)
    if claims.expires_at <= dt.datetime.now(dt.UTC):
        raise Unauthorized("the access token has expired; refresh it or sign in again")
    return claims


@functools.lru_cache(maxsize=4096)
def _verified_claims(token: str, key: str) -> TokenClaims:
    """Signature and claims of a token, checked once per token (a console sends the same one many times a
    second); the expiry is still checked on every use by ``read_token``, revocation by the caller."""
    try:
        claims = jwt.decode(
            token, key, algorithms=[_ALGORITHM], audience=_AUDIENCE, options={"require": ["sub", "exp", "role"]}
        )
        session_id, client_id = claims.get("sid"), claims.get("cid")
        if (session_id is None) == (client_id is None):
            raise ValueError("neither a session nor a client")
        return TokenClaims(
            user_id=int(claims["sub"]),
            role=Role(claims["role"]),
            expires_at=dt.datetime.fromtimestamp(claims["exp"], dt.UTC),
            session_id=None if session_id is None else str(session_id),
            client_id=None if client_id is None else int(client_id),
            scopes=frozenset(str(claims.get("scope") or "").split()),
        )
    except jwt.ExpiredSignatureError as e:
        raise Unauthorized("the access token has expired; refresh it or sign in again") from e
    except (jwt.InvalidTokenError, ValueError, KeyError, TypeError) as e:
        raise Unauthorized("the access token is not valid; sign in again") from e
