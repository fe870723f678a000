"""Accounts, sign-in and the first-admin set-up (there is no built-in default password)."""

from __future__ import annotations

import hmac

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.engine import serialize_writes
from backend.db.tables import Role, User
from backend.errors import Conflict, Forbidden, NotFound, Unauthorized
from backend.schemas.common import Page
from backend.schemas.users import AdminSetup, UserCreate, UserPublic, UserUpdate
from backend.security import DUMMY_HASH, NO_PASSWORD, hash_password, verify_password
from backend.services import audit


def count(db: Session, *, people_only: bool = False) -> int:
    """Accounts; ``people_only`` leaves out system accounts that have no password (e.g. the demo-data author)."""
    query = select(func.count()).select_from(User)
    if people_only:
        query = query.where(User.password_hash != NO_PASSWORD)
    return db.scalar(query) or 0


def authenticate(db: Session, username: str, password: str) -> User:
    user = db.scalar(select(User).where(User.username == username))
    ok = verify_password(user.password_hash if user else DUMMY_HASH, password)
    if user is None or not ok:
        audit.record(db, None, "login_failed", "user", None, {"username": username[:64]}, username=username[:64])
        db.commit()
        raise Unauthorized("wrong user name or password")
    if not user.is_active:
        raise Unauthorized(f"user {username!r} is deactivated; ask an administrator")
    audit.record(db, user, "login", "user", user.id)
    db.commit()
    return user


def get(db: Session, user_id: int) -> User:
    user = db.get(User, user_id)
    if user is None:
        raise NotFound("user", user_id)
    return user


def create(db: Session, body: UserCreate, by: User | None) -> User:
    if db.scalar(select(User.id).where(User.username == body.username)) is not None:
        raise Conflict(f"user name {body.username!r} is taken; choose another")
    user = User(
        username=body.username, full_name=body.full_name, role=body.role, password_hash=hash_password(body.password)
    )
    db.add(user)
    db.flush()
    audit.record(db, by or user, "create", "user", user.id, {"role": body.role.value})
    db.commit()
    return user


def create_first_admin(db: Session, body: AdminSetup, expected_token: str) -> User:
    """Create the first admin, only while there are no users, and only with the token printed at start-up."""
    if not hmac.compare_digest(body.setup_token.encode(), expected_token.encode()):
        raise Forbidden("setup_token does not match the one `sonospine serve` printed at start-up")
    serialize_writes(db, "first-admin")
    if count(db, people_only=True) > 0:
        raise Conflict("the first admin already exists; sign in, or ask an admin for an account")
    return create(
        db,
        UserCreate(username=body.username, password=body.password, full_name=body.full_name, role=Role.admin),
        by=None,
    )


def update(db: Session, user_id: int, body: UserUpdate, by: User) -> User:
    user = get(db, user_id)
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    if user.id == by.id and (changes.get("role", Role.admin) != Role.admin or changes.get("is_active") is False):
        raise Conflict("you cannot remove your own admin role or deactivate yourself; ask another admin")
    if "password" in changes:
        user.password_hash = hash_password(changes.pop("password"))
        changes["password"] = "changed"
    detail = {k: str(v) for k, v in changes.items()}
    if "role" in changes and changes["role"] != user.role:
        detail["role"] = f"{user.role.value} → {changes['role'].value}"  # the trail says what it was
    for key in ("full_name", "role", "is_active"):
        if key in changes:
            setattr(user, key, changes[key])
    audit.record(db, by, "update", "user", user.id, detail)
    db.commit()
    return user


def list_users(db: Session, *, limit: int, offset: int) -> Page[UserPublic]:
    total = count(db)
    rows = db.scalars(select(User).order_by(User.id).limit(limit).offset(offset)).all()
    return Page(items=[UserPublic.model_validate(u) for u in rows], total=total, limit=limit, offset=offset)
