"""The audit trail: who did what to which record, and when (reads of patient data included).

An entry is added to the caller's transaction, so it commits together with the change it describes (or, for a
read, is committed by the caller right after).
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.tables import AuditEvent, User
from backend.schemas.audit import AuditEventPublic
from backend.schemas.common import Page
from backend.services.audit_sink import SINK_KEY

OK, REFUSED = "ok", "refused"
OUTCOMES = (OK, REFUSED)
# Actions that are refusals by their nature (a wrong password is turned down, whoever records it).
REFUSED_ACTIONS = frozenset({"login_failed", "refused"})


def record(
    db: Session,
    by: User | None,
    action: str,
    resource: str,
    resource_id: object = None,
    detail: dict[str, Any] | None = None,
    *,
    username: str | None = None,
    outcome: str | None = None,
) -> None:
    db.add(
        AuditEvent(
            user_id=by.id if by is not None else None,
            username=by.username if by is not None else (username or "anonymous"),
            action=action,
            resource=resource,
            resource_id=None if resource_id is None else str(resource_id),
            detail=detail or {},
            outcome=outcome or (REFUSED if action in REFUSED_ACTIONS else OK),
        )
    )


def record_read(db: Session, by: User, resource: str, resource_id: object = None, **detail: Any) -> None:
    """A read of patient data: through the app's group-commit sink when there is one, else committed here."""
    sink = db.info.get(SINK_KEY)
    if sink is None:
        record(db, by, "read", resource, resource_id, detail or None)
        db.commit()
        return
    sink.put(
        {
            "at": utcnow(),
            "user_id": by.id,
            "username": by.username,
            "action": "read",
            "resource": resource,
            "resource_id": None if resource_id is None else str(resource_id),
            "detail": detail,
            "outcome": OK,
        }
    )


def entry(
    by: User | None,
    action: str,
    resource: str,
    resource_id: object = None,
    detail: dict[str, Any] | None = None,
    *,
    username: str | None = None,
) -> dict[str, Any]:
    """An audit row for the group-commit sink (``AuditSink.put``), for events that must not wait for a disk sync:
    reads, refused requests, throttled sign-ins."""
    return {
        "at": utcnow(),
        "user_id": by.id if by is not None else None,
        "username": by.username if by is not None else (username or "anonymous")[:64],
        "action": action,
        "resource": resource,
        "resource_id": None if resource_id is None else str(resource_id)[:64],
        "detail": detail or {},
    }


def list_events(
    db: Session,
    *,
    limit: int,
    offset: int,
    resource: str | None = None,
    resource_id: str | None = None,
    user_id: int | None = None,
    since: dt.datetime | None = None,
    until: dt.datetime | None = None,
    action: str | None = None,
    outcome: str | None = None,
    who: str | None = None,
) -> Page[AuditEventPublic]:
    """Newest first. ``who``: part of the user name (case-insensitive); ``until`` is exclusive."""
    sink = db.info.get(SINK_KEY)
    if sink is not None:
        sink.flush()  # the reader sees every read recorded so far
    query = select(AuditEvent)
    if resource is not None:
        query = query.where(AuditEvent.resource == resource)
    if resource_id is not None:
        query = query.where(AuditEvent.resource_id == resource_id)
    if user_id is not None:
        query = query.where(AuditEvent.user_id == user_id)
    if since is not None:
        query = query.where(AuditEvent.at >= since)
    if until is not None:
        query = query.where(AuditEvent.at < until)
    if action is not None:
        query = query.where(AuditEvent.action == action)
    if outcome is not None:
        query = query.where(AuditEvent.outcome == outcome)
    if who:
        pattern = f"%{who.lower()}%"
        query = query.where(func.lower(AuditEvent.username).like(pattern))
    total = db.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = db.scalars(query.order_by(AuditEvent.id.desc()).limit(limit).offset(offset)).all()
    return Page(items=[AuditEventPublic.model_validate(r) for r in rows], total=total, limit=limit, offset=offset)
