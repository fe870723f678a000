"""Passwords (argon2id) and access tokens (short-lived HS256 JWTs)."""

from __future__ import annotations

import datetime as dt
import functools
from dataclasses import dataclass

import jwt
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

from backend.db.tables import Role
from backend.errors import Unauthorized

MIN_PASSWORD_LENGTH = 10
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


@dataclass(frozen=True)
class TokenClaims:
    user_id: int
    role: Role
    expires_at: dt.datetime


def issue_token(user_id: int, role: Role, key: str, ttl_s: int, now: dt.datetime | None = None) -> str:
    now = now or dt.datetime.now(dt.UTC)
    claims = {
        "sub": str(user_id),
        "role": role.value,
        "aud": _AUDIENCE,
        "iat": int(now.timestamp()),
        "exp": int((now + dt.timedelta(seconds=ttl_s)).timestamp()),
    }
    return jwt.encode(claims, key, algorithm=_ALGORITHM)


def read_token(token: str, key: str) -> TokenClaims:
    claims = _verified_claims(token, key)
    if claims.expires_at <= dt.datetime.now(dt.UTC):
        raise Unauthorized("the access token has expired; sign in again")
    return claims


@functools.lru_cache(maxsize=4096)
def _verified_claims(token: str, key: str) -> TokenClaims:
    """Signature and claims of a token, checked once per token (a console sends the same one many times a
    second); the expiry is still checked on every use by ``read_token``."""
    try:
        claims = jwt.decode(
            token, key, algorithms=[_ALGORITHM], audience=_AUDIENCE, options={"require": ["sub", "exp", "role"]}
        )
        return TokenClaims(
            user_id=int(claims["sub"]),
            role=Role(claims["role"]),
            expires_at=dt.datetime.fromtimestamp(claims["exp"], dt.UTC),
        )
    except jwt.ExpiredSignatureError as e:
        raise Unauthorized("the access token has expired; sign in again") from e
    except (jwt.InvalidTokenError, ValueError, KeyError) as e:
        raise Unauthorized("the access token is not valid; sign in again") from e
