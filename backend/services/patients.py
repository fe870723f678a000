"""Patients: demographics with a derived BMI; every read of a record is audited."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from backend.db.tables import Patient, User
from backend.errors import Conflict, InvalidInput, NotFound
from backend.schemas.common import Page
from backend.schemas.patients import PatientCreate, PatientPublic, PatientUpdate, physiology_problem
from backend.services import audit


def _plain(value: object) -> object:
    """A value as the audit trail stores it (JSON): dates as ISO text, enums as their value."""
    if isinstance(value, dt.date):
        return value.isoformat()
    return getattr(value, "value", value)


def _public(p: Patient) -> PatientPublic:
    return PatientPublic.model_validate(p)


def load(db: Session, patient_id: int) -> Patient:
    patient = db.get(Patient, patient_id)
    if patient is None:
        raise NotFound("patient", patient_id)
    return patient


def get(db: Session, patient_id: int, by: User) -> PatientPublic:
    patient = load(db, patient_id)
    audit.record_read(db, by, "patient", patient_id)
    return _public(patient)


def create(db: Session, body: PatientCreate, by: User) -> PatientPublic:
    if db.scalar(select(Patient.id).where(Patient.mrn == body.mrn)) is not None:
        raise Conflict(f"a patient with MRN {body.mrn!r} already exists; open that record instead")
    patient = Patient(**body.model_dump())
    db.add(patient)
    db.flush()
    audit.record(db, by, "create", "patient", patient.id)
    db.commit()
    return _public(patient)


def update(db: Session, patient_id: int, body: PatientUpdate, by: User) -> PatientPublic:
    patient = load(db, patient_id)
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    merged = {
        "height_cm": changes.get("height_cm", patient.height_cm),
        "weight_kg": changes.get("weight_kg", patient.weight_kg),
        "birth_date": changes.get("birth_date", patient.birth_date),
    }
    problem = physiology_problem(**merged)
    if problem:
        field = next((k for k in merged if k in changes), "height_cm")
        raise InvalidInput(field, changes.get(field), problem)
    before = {key: _plain(getattr(patient, key)) for key in changes}
    for key, value in changes.items():
        setattr(patient, key, value)
    diff = {key: [before[key], _plain(value)] for key, value in changes.items() if before[key] != _plain(value)}
    audit.record(db, by, "update", "patient", patient.id, {"fields": sorted(changes), "changes": diff})
    db.commit()
    return _public(patient)


def search(db: Session, by: User, *, q: str | None, limit: int, offset: int) -> Page[PatientPublic]:
    query = select(Patient)
    if q:
        pattern = f"%{q.lower()}%"
        query = query.where(
            or_(
                func.lower(Patient.mrn).like(pattern),
                func.lower(Patient.family_name).like(pattern),
                func.lower(Patient.given_name).like(pattern),
            )
        )
    total = db.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = db.scalars(query.order_by(Patient.family_name, Patient.given_name, Patient.id).limit(limit).offset(offset))
    items = [_public(p) for p in rows]
    audit.record_read(db, by, "patient", None, query=q, returned=[p.id for p in items])
    return Page(items=items, total=total, limit=limit, offset=offset)
