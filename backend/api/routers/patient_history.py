from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import IdPath, PatientReader, SessionDep
from backend.schemas.audit import AuditEventPublic
from backend.services import patient_history

router = APIRouter(prefix="/patients", tags=["patients"])


@router.get("/{patient_id}/history", response_model=list[AuditEventPublic])
def get_patient_history(patient_id: IdPath, db: SessionDep, by: PatientReader) -> list[AuditEventPublic]:
    """Who created the record and each edit of its demographics: fields with their old and new values."""
    return patient_history.history(db, patient_id, by)
