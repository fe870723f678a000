"""Using a worklist entry: the patient matched by ID (the MRN) or created from the entry's demographics.

Refused with :class:`WorklistEntryInvalid`, naming the field, when the entry lacks what the record needs (the
patient ID always; name, birth date, sex, height and weight to create a new patient); nothing is written then.
"""

from __future__ import annotations

import datetime as dt

from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.archive.worklist import WorklistEntry
from backend.db.tables import Patient, Sex, User
from backend.errors import WorklistEntryInvalid
from backend.schemas.patients import PatientCreate
from backend.services import audit
from backend.services import patients as patient_service

_SEX = {"F": Sex.female, "M": Sex.male, "O": Sex.other, "": Sex.unknown}


def _create_body(entry: WorklistEntry) -> PatientCreate:
    family, _, given = entry.patient_name.partition("^")
    for field, value, why in (
        ("patient_name", family.strip(), "a family name"),
        ("birth_date", entry.birth_date, "a birth date (YYYYMMDD)"),
        ("height_m", entry.height_m, "the patient's height (Patient's Size, m)"),
        ("weight_kg", entry.weight_kg, "the patient's weight (Patient's Weight, kg)"),
    ):
        if not value:
            raise WorklistEntryInvalid(
                field, value, f"a new patient needs {why}; complete the order in the hospital system"
            )
    try:
        birth = dt.datetime.strptime(entry.birth_date, "%Y%m%d").date()
    except ValueError:
        raise WorklistEntryInvalid("birth_date", entry.birth_date, "the birth date must be YYYYMMDD") from None
    try:
        return PatientCreate(
            mrn=entry.patient_id,
            family_name=family.strip(),
            given_name=given.split("^")[0].strip() or "-",
            birth_date=birth,
            sex=_SEX.get(entry.sex, Sex.unknown),
            height_cm=round(float(entry.height_m or 0) * 100.0, 1),
            weight_kg=float(entry.weight_kg or 0),
        )
    except ValidationError as exc:
        first = exc.errors()[0]
        raise WorklistEntryInvalid(
            ".".join(str(p) for p in first["loc"]) or "entry", first.get("input"), first["msg"]
        ) from None


def patient_for(db: Session, entry: WorklistEntry, by: User) -> tuple[int, bool]:
    """(patient id, created) for the entry's patient."""
    if not entry.patient_id:
        raise WorklistEntryInvalid(
            "patient_id", entry.patient_id, "the worklist entry has no patient ID; the order must name the patient"
        )
    found = db.scalar(select(Patient.id).where(Patient.mrn == entry.patient_id))
    if found is not None:
        audit.record(db, by, "match", "patient", found, {"from": "worklist", "accession": entry.accession_number})
        db.commit()
        return found, False
    created = patient_service.create(db, _create_body(entry), by)
    return created.id, True
