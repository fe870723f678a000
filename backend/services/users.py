"""Accounts, the password check of a sign-in, lockout, and the first-admin set-up (there is no default password).

Every refusal that concerns an account is audited (and changes nothing else): a password the policy refuses, a
failed sign-in, a lockout, a sign-in on a locked account. A password change and a deactivation end every sign-in
session of the account (``auth_sessions.revoke_all``).
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.engine import serialize_writes
from backend.db.tables import Role, User
from backend.errors import AccountLocked, Conflict, Forbidden, NotFound, Unauthorized, WeakPassword
from backend.schemas.common import Page
from backend.schemas.users import AdminSetup, UserCreate, UserPublic, UserUpdate
from backend.security import DUMMY_HASH, NO_PASSWORD, hash_password
from backend.services import audit, auth_sessions
from backend.services.password_policy import PasswordPolicy

WRONG_CREDENTIALS = "wrong user name or password"


def count(db: Session, *, people_only: bool = False) -> int:
    """Accounts; ``people_only`` leaves out system accounts that have no password (e.g. the demo-data author)."""
    query = select(func.count()).select_from(User)
    if people_only:
        query = query.where(User.password_hash != NO_PASSWORD)
    return db.scalar(query) or 0


@dataclass(frozen=True)
class SignInCandidate:
    """What the password of a sign-in is checked against (an unknown name gets the dummy hash: same timing)."""

    user_id: int | None
    password_hash: str


def candidate(db: Session, username: str) -> SignInCandidate:
    """Before the password is hashed: refuse a locked account (audited), else what to verify against."""
    user = db.scalar(select(User).where(User.username == username))
    if user is None:
        return SignInCandidate(None, DUMMY_HASH)
    if user.locked_at is not None:
        audit.record(db, user, "login_refused", "user", user.id, {"reason": "locked"})
        db.commit()
        raise AccountLocked(
            f"account {username!r} is locked since {user.locked_at:%Y-%m-%d %H:%M} UTC after "
            f"{user.failed_logins} failed sign-ins in a row; an administrator can unlock it (Users page, or "
            f"POST /api/v1/users/{user.id}/unlock)"
        )
    return SignInCandidate(user.id, user.password_hash)


def sign_in_failed(db: Session, username: str, user_id: int | None, source: str, lockout_after: int) -> None:
    """Record a wrong password (audited); lock the account at ``lockout_after`` failures in a row."""
    user = db.get(User, user_id) if user_id is not None else None
    detail = {"username": username[:64], "source": source[:64]}
    audit.record(db, None, "login_failed", "user", user_id, detail, username=username[:64])
    if user is not None:
        user.failed_logins += 1
        if user.failed_logins >= lockout_after and user.locked_at is None:
            user.locked_at = utcnow()
            audit.record(
                db,
                None,
                "account_locked",
                "user",
                user.id,
                {**detail, "failures": user.failed_logins},
                username="system",
            )
    db.commit()


def sign_in_succeeded(db: Session, user_id: int) -> User:
    """The password matched: the account (refused if deactivated), with its failure count reset."""
    user = get(db, user_id)
    if not user.is_active:
        audit.record(db, user, "login_refused", "user", user.id, {"reason": "deactivated"})
        db.commit()
        raise Unauthorized(f"user {user.username!r} is deactivated; ask an administrator")
    user.failed_logins = 0
    audit.record(db, user, "login", "user", user.id)
    return user  # the caller starts the session and commits


def unlock(db: Session, user_id: int, by: User) -> User:
    user = get(db, user_id)
    if user.locked_at is None:
        raise Conflict(f"account {user.username!r} is not locked")
    audit.record(db, by, "unlock", "user", user.id, {"failures": user.failed_logins})
    user.locked_at, user.failed_logins = None, 0
    db.commit()
    return user


def get(db: Session, user_id: int) -> User:
    user = db.get(User, user_id)
    if user is None:
        raise NotFound("user", user_id)
    return user


def _checked_password(
    db: Session, policy: PasswordPolicy, password: str, username: str, full_name: str, by: User | None, target: object
) -> str:
    """The argon2 hash of an acceptable password; a refused one is audited and raises ``WeakPassword``."""
    try:
        policy.check(password, username=username, full_name=full_name)
    except WeakPassword as e:
        audit.record(db, by, "password_refused", "user", target, {"username": username, "reason": e.allowed})
        db.commit()
        raise
    return hash_password(password)


def create(db: Session, body: UserCreate, by: User | None, policy: PasswordPolicy) -> User:
    if db.scalar(select(User.id).where(User.username == body.username)) is not None:
        raise Conflict(f"user name {body.username!r} is taken; choose another")
    password_hash = _checked_password(db, policy, body.password, body.username, body.full_name, by, None)
    user = User(username=body.username, full_name=body.full_name, role=body.role, password_hash=password_hash)
    db.add(user)
    db.flush()
    audit.record(db, by or user, "create", "user", user.id, {"role": body.role.value})
    db.commit()
    return user


def create_first_admin(db: Session, body: AdminSetup, expected_token: str, policy: PasswordPolicy) -> User:
    """Create the first admin, only while there are no users, and only with the token printed at start-up."""
    if not hmac.compare_digest(body.setup_token.encode(), expected_token.encode()):
        audit.record(db, None, "setup_refused", "user", None, {"username": body.username}, username=body.username)
        db.commit()
        raise Forbidden("setup_token does not match the one `sonospine serve` printed at start-up")
    serialize_writes(db, "first-admin")
    if count(db, people_only=True) > 0:
        raise Conflict("the first admin already exists; sign in, or ask an admin for an account")
    return create(
        db,
        UserCreate(username=body.username, password=body.password, full_name=body.full_name, role=Role.admin),
        by=None,
        policy=policy,
    )


@dataclass(frozen=True)
class UpdateResult:
    user: User
    sessions_revoked: int  # > 0 after a password change or a deactivation


def update(db: Session, user_id: int, body: UserUpdate, by: User, policy: PasswordPolicy) -> UpdateResult:
    user = get(db, user_id)
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    if user.id == by.id and (changes.get("role", Role.admin) != Role.admin or changes.get("is_active") is False):
        raise Conflict("you cannot remove your own admin role or deactivate yourself; ask another admin")
    revoke = None
    if "password" in changes:
        full_name = changes.get("full_name", user.full_name)
        user.password_hash = _checked_password(
            db, policy, changes.pop("password"), user.username, full_name, by, user.id
        )
        user.password_changed_at = utcnow()
        changes["password"] = "changed"
        revoke = "password changed"
    if changes.get("is_active") is False and user.is_active:
        revoke = "account deactivated"
    detail = {k: str(v) for k, v in changes.items()}
    if "role" in changes and changes["role"] != user.role:
        detail["role"] = f"{user.role.value} → {changes['role'].value}"  # the trail says what it was
    for key in ("full_name", "role", "is_active"):
        if key in changes:
            setattr(user, key, changes[key])
    revoked = auth_sessions.revoke_all(db, user.id, revoke) if revoke else 0
    audit.record(db, by, "update", "user", user.id, {**detail, "sessions_ended": revoked})
    db.commit()
    return UpdateResult(user, revoked)


def change_own_password(db: Session, user: User, new_password: str, policy: PasswordPolicy) -> int:
    """A person's own new password (the current one was checked by the caller); every session ends."""
    row = get(db, user.id)
    row.password_hash = _checked_password(db, policy, new_password, row.username, row.full_name, row, row.id)
    row.password_changed_at = utcnow()
    revoked = auth_sessions.revoke_all(db, row.id, "password changed")
    audit.record(db, row, "change_password", "user", row.id, {"sessions_ended": revoked})
    db.commit()
    return revoked


def revoke_sessions(db: Session, user_id: int, by: User) -> int:
    user = get(db, user_id)
    revoked = auth_sessions.revoke_all(db, user.id, f"ended by {by.username}")
    audit.record(db, by, "revoke_sessions", "user", user.id, {"sessions_ended": revoked})
    db.commit()
    return revoked


def list_users(db: Session, *, limit: int, offset: int) -> Page[UserPublic]:
    total = count(db)
    rows = db.scalars(select(User).order_by(User.id).limit(limit).offset(offset)).all()
    return Page(items=[UserPublic.model_validate(u) for u in rows], total=total, limit=limit, offset=offset)
