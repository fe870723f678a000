from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import (
    DemographicsEditor,
    IdPath,
    Limit,
    Offset,
    PatientCreator,
    PatientEditor,
    PatientReader,
    SessionDep,
    StateDep,
)
from backend.schemas.common import Page
from backend.schemas.patients import ForceProposal, PatientCreate, PatientPublic, PatientUpdate
from backend.services import force_proposal, patients

router = APIRouter(prefix="/patients", tags=["patients"])


@router.get("", response_model=Page[PatientPublic])
def search_patients(
    db: SessionDep,
    by: PatientReader,
    q: Annotated[str | None, Query(max_length=64, description="part of MRN or name")] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[PatientPublic]:
    return patients.search(db, by, q=q, limit=limit, offset=offset)


@router.post("", response_model=PatientPublic, status_code=201)
def create_patient(body: PatientCreate, db: SessionDep, by: PatientCreator) -> PatientPublic:
    return patients.create(db, body, by)


@router.get("/{patient_id}", response_model=PatientPublic)
def get_patient(patient_id: IdPath, db: SessionDep, by: PatientReader) -> PatientPublic:
    return patients.get(db, patient_id, by)


@router.patch("/{patient_id}", response_model=PatientPublic)
def update_patient(patient_id: IdPath, body: PatientUpdate, db: SessionDep, by: DemographicsEditor) -> PatientPublic:
    """Edit demographics (audited with each field's old and new value); the BMI follows height and weight."""
    return patients.update(db, patient_id, body, by)


@router.get("/{patient_id}/force-proposal", response_model=ForceProposal)
def propose_force(patient_id: IdPath, db: SessionDep, by: PatientEditor, state: StateDep) -> ForceProposal:
    """The force a scan of this patient would use: the preset covering the BMI, and why."""
    return force_proposal.propose(db, patient_id, by, ceiling_n=state.settings.force_ceiling_n)
