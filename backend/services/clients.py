"""Machine clients (OAuth 2.0 client credentials): a hospital system's identity, secret and scopes.

A client acts as one integration account (audit entries name that account and the client) and its tokens carry
only the scopes the client was given, and of those only the ones it asked for. The secret is shown once, when the
client is made or its secret rotated; a rotation keeps the previous secret working for ``client_secret_grace_s``
so the hospital system can switch without an outage. Deactivating a client ends its tokens at the next request.
"""

from __future__ import annotations

import datetime as dt
import secrets

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.tables import OAuthClient, Role, User
from backend.errors import Conflict, InvalidGrant, InvalidInput, NotFound
from backend.schemas.clients import ClientCreate, ClientPublic, ClientSecret, ClientUpdate
from backend.schemas.common import Page
from backend.security import digest_matches, new_secret, secret_digest
from backend.services import audit


def load(db: Session, client_pk: int) -> OAuthClient:
    client = db.get(OAuthClient, client_pk)
    if client is None:
        raise NotFound("client", client_pk)
    return client


def _account(db: Session, user_id: int) -> User:
    user = db.get(User, user_id)
    if user is None:
        raise InvalidInput("user_id", user_id, "it must name an existing integration account")
    if user.role != Role.integration:
        raise InvalidInput(
            "user_id", user_id, f"account {user.username!r} has role {user.role.value!r}; clients act as integration"
        )
    return user


def create(db: Session, body: ClientCreate, by: User) -> ClientSecret:
    user = _account(db, body.user_id)
    if db.scalar(select(OAuthClient.id).where(OAuthClient.name == body.name)) is not None:
        raise Conflict(f"a client named {body.name!r} already exists; choose another name")
    secret = new_secret()
    client = OAuthClient(
        client_id=f"sc_{secrets.token_urlsafe(12)}",
        name=body.name,
        user_id=user.id,
        scopes=sorted(set(body.scopes)),
        secret_hash=secret_digest(secret),
        created_by_id=by.id,
    )
    db.add(client)
    db.flush()
    audit.record(db, by, "create", "client", client.id, {"client_id": client.client_id, "scopes": client.scopes})
    db.commit()
    return ClientSecret(client=ClientPublic.model_validate(client), client_secret=secret)


def rotate(db: Session, client_pk: int, by: User, grace_s: int) -> ClientSecret:
    client = load(db, client_pk)
    if not client.is_active:
        raise Conflict(f"client {client.client_id!r} is deactivated; activate it before rotating its secret")
    secret = new_secret()
    now = utcnow()
    client.previous_secret_hash = client.secret_hash
    client.previous_secret_expires_at = now + dt.timedelta(seconds=grace_s)
    client.secret_hash, client.secret_created_at = secret_digest(secret), now
    audit.record(db, by, "rotate_secret", "client", client.id, {"previous_valid_s": grace_s})
    db.commit()
    return ClientSecret(client=ClientPublic.model_validate(client), client_secret=secret)


def update(db: Session, client_pk: int, body: ClientUpdate, by: User) -> OAuthClient:
    client = load(db, client_pk)
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    if "scopes" in changes:
        client.scopes = sorted(set(changes["scopes"]))
    if "is_active" in changes:
        client.is_active = changes["is_active"]
    if "name" in changes:
        client.name = changes["name"]
    audit.record(db, by, "update", "client", client.id, {k: str(v) for k, v in changes.items()})
    db.commit()
    return client


def authenticate(db: Session, client_id: str, client_secret: str) -> OAuthClient:
    """The client whose current (or, within its grace, previous) secret this is; ``InvalidGrant`` otherwise."""
    client = db.scalar(select(OAuthClient).where(OAuthClient.client_id == client_id[:64]))
    if client is None:
        raise InvalidGrant("unknown client or wrong client secret", code="invalid_client")
    now = utcnow()
    current = digest_matches(client_secret, client.secret_hash)
    previous = (
        client.previous_secret_expires_at is not None
        and client.previous_secret_expires_at > now
        and digest_matches(client_secret, client.previous_secret_hash)
    )
    if not (current or previous):
        raise InvalidGrant("unknown client or wrong client secret", code="invalid_client")
    if not client.is_active:
        raise InvalidGrant(f"client {client.client_id!r} is deactivated; ask an administrator", code="invalid_client")
    user = db.get(User, client.user_id)
    if user is None or not user.is_active:
        raise InvalidGrant(
            f"the account client {client.client_id!r} acts as is deactivated; ask an administrator",
            code="invalid_client",
        )
    return client


def granted_scopes(client: OAuthClient, requested: str | None) -> frozenset[str]:
    """The scopes of a token: the ones asked for (all of the client's when none are), never more than it has."""
    allowed = frozenset(client.scopes)
    if not requested:
        return allowed
    asked = frozenset(requested.split())
    extra = asked - allowed
    if extra:
        raise InvalidGrant(
            f"scope {' '.join(sorted(extra))!r} is not granted to this client; it may ask for: "
            f"{' '.join(sorted(allowed)) or '(none)'}",
            code="invalid_scope",
            status_code=400,
        )
    return asked


def list_clients(db: Session, *, limit: int, offset: int) -> Page[ClientPublic]:
    total = db.scalar(select(func.count()).select_from(OAuthClient)) or 0
    rows = db.scalars(select(OAuthClient).order_by(OAuthClient.id).limit(limit).offset(offset)).all()
    return Page(items=[ClientPublic.model_validate(c) for c in rows], total=total, limit=limit, offset=offset)
