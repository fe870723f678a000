"""A patient record's history: its creation and every edit of its demographics (who, when, what changed)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.tables import AuditEvent, User
from backend.schemas.audit import AuditEventPublic
from backend.services import audit, patients

CHANGES = ("create", "update")


def history(db: Session, patient_id: int, by: User, *, limit: int = 200) -> list[AuditEventPublic]:
    """Newest first; reads of the record are in the audit trail but not here."""
    patients.load(db, patient_id)
    rows = db.scalars(
        select(AuditEvent)
        .where(
            AuditEvent.resource == "patient",
            AuditEvent.resource_id == str(patient_id),
            AuditEvent.action.in_(CHANGES),
        )
        .order_by(AuditEvent.id.desc())
        .limit(limit)
    ).all()
    audit.record_read(db, by, "patient_history", patient_id)
    return [AuditEventPublic.model_validate(r) for r in rows]
