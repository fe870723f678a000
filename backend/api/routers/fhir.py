"""FHIR R5 read endpoints for hospital systems (``application/fhir+json``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path
from fastapi.responses import JSONResponse

from backend.api.deps import IdPath, ReportReader, SessionDep, StateDep
from backend.db.tables import Patient
from backend.exports import fhir
from backend.services import audit, patients

router = APIRouter(prefix="/fhir", tags=["fhir"])

FHIR_JSON = "application/fhir+json"
_RESPONSES: dict[int | str, dict[str, Any]] = {200: {"content": {FHIR_JSON: {}}}}


def _fhir(body: dict[str, Any]) -> JSONResponse:
    return JSONResponse(body, media_type=FHIR_JSON)


@router.get("/DiagnosticReport/{scan_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_diagnostic_report(scan_id: IdPath, db: SessionDep, by: ReportReader, state: StateDep) -> JSONResponse:
    """The scan's report; ``result`` references one Observation per angle, ``subject`` the Patient."""
    # Links are built from the configured public URL, never from the request's Host header (which a client sets).
    body = fhir.diagnostic_report(db, scan_id, state.settings.public_url)
    audit.record_read(db, by, "scan_export", scan_id, format="fhir")
    return _fhir(body)


@router.get("/Observation/{observation_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_observation(
    observation_id: Annotated[str, Path(max_length=80, pattern=r"^[A-Za-z0-9.-]+$")],
    db: SessionDep,
    by: ReportReader,
) -> JSONResponse:
    body = fhir.observation(db, observation_id)
    audit.record_read(db, by, "scan_export", observation_id, format="fhir")
    return _fhir(body)


@router.get("/Patient/{patient_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_patient(patient_id: IdPath, db: SessionDep, by: ReportReader) -> JSONResponse:
    patient: Patient = patients.load(db, patient_id)
    audit.record_read(db, by, "patient", patient_id, format="fhir")
    return _fhir(fhir.patient_resource(patient))
