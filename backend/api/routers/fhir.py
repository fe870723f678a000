"""FHIR R5 endpoints for hospital systems (``application/fhir+json``): read, search, the CapabilityStatement.

Errors on these routes are FHIR OperationOutcomes (with the same ``detail`` a person can act on), so a FHIR
client reads them like any other server's.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable, Coroutine
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute

from backend.api.deps import IdPath, ReportReader, SessionDep, StateDep
from backend.api.errors import _validation_message
from backend.errors import BackendError
from backend.exports import fhir, fhir_capability, fhir_search
from backend.services import audit, patients, refusals

FHIR_JSON = "application/fhir+json"
_RESPONSES: dict[int | str, dict[str, Any]] = {200: {"content": {FHIR_JSON: {}}}}
_ISSUE_CODES = {400: "invalid", 401: "login", 403: "forbidden", 404: "not-found", 409: "conflict", 422: "invalid"}


def operation_outcome(status: int, code: str, detail: str) -> JSONResponse:
    body = {
        "resourceType": "OperationOutcome",
        "issue": [{"severity": "error", "code": _ISSUE_CODES.get(status, "processing"), "diagnostics": detail}],
        "detail": detail,  # the console's and SonoSpine clients' error field
        "code": code,
    }
    return JSONResponse(body, status_code=status, media_type=FHIR_JSON)


class FhirRoute(APIRoute):
    """Turns the backend's errors on FHIR routes into OperationOutcomes (audited like any refusal)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def route(request: Request) -> Response:
            try:
                return await handler(request)
            except BackendError as e:
                refusals.record(request, e.status_code, e.code, e.message)
                headers = {"WWW-Authenticate": "Bearer"} if e.status_code == 401 else None
                response = operation_outcome(e.status_code, e.code, e.message)
                if headers:
                    response.headers.update(headers)
                return response
            except RequestValidationError as e:
                message = _validation_message(list(e.errors()))
                refusals.record(request, 422, "invalid_input", message)
                return operation_outcome(422, "invalid_input", message)

        return route


# Errors here are OperationOutcomes in application/fhir+json (replacing the API's JSON error bodies for these codes).
_OUTCOME = {"description": "an OperationOutcome saying what went wrong", "content": {FHIR_JSON: {}}}
FHIR_ERRORS: dict[int | str, dict[str, Any]] = {status: _OUTCOME for status in (400, 401, 403, 404, 409, 422)}
router = APIRouter(prefix="/fhir", tags=["fhir"], route_class=FhirRoute, responses=FHIR_ERRORS)


def _fhir(body: dict[str, Any]) -> JSONResponse:
    return JSONResponse(body, media_type=FHIR_JSON)


def context(request: Request, state: StateDep) -> fhir.FhirContext:
    """Links are built from the configured public URL, never from the request's Host header (a client sets it)."""
    settings = state.settings.fhir
    return fhir.FhirContext(state.settings.public_url.rstrip("/"), settings.mrn_system, settings.code_system)


def _params(request: Request) -> dict[str, list[str]]:
    params: dict[str, list[str]] = {}
    for key, value in request.query_params.multi_items():
        params.setdefault(key, []).append(value)
    return params


@router.get("/metadata", response_class=JSONResponse, responses=_RESPONSES)
def capability_statement(request: Request, state: StateDep) -> JSONResponse:
    """The CapabilityStatement: resources, interactions and search parameters (public, as FHIR expects)."""
    date = dt.datetime.now(dt.UTC).replace(microsecond=0).isoformat()
    return _fhir(fhir_capability.capability_statement(context(request, state), date))


@router.get(f"/CodeSystem/{fhir_capability.CODE_SYSTEM_ID}", response_class=JSONResponse, responses=_RESPONSES)
def code_system(request: Request, state: StateDep, _: ReportReader) -> JSONResponse:
    """SonoSpine's own codes (the spinous-process angle, the Cobb estimate and its interval)."""
    return _fhir(fhir_capability.code_system(context(request, state)))


@router.get("/Patient", response_class=JSONResponse, responses=_RESPONSES)
def search_patients(request: Request, db: SessionDep, by: ReportReader, state: StateDep) -> JSONResponse:
    """Search: ``identifier`` (MRN), ``family``, ``given``, ``name``, ``birthdate``, ``gender``, ``_id``."""
    body, ids = fhir_search.search_patients(db, _params(request), context(request, state))
    audit.record_read(db, by, "patient", None, format="fhir", query=str(request.query_params)[:300], returned=ids)
    return _fhir(body)


@router.get("/DiagnosticReport", response_class=JSONResponse, responses=_RESPONSES)
def search_reports(request: Request, db: SessionDep, by: ReportReader, state: StateDep) -> JSONResponse:
    """Search: ``subject``/``patient``, ``status``, ``date``, ``code``, ``_id``."""
    body, ids = fhir_search.search_reports(db, _params(request), context(request, state))
    audit.record_read(db, by, "scan_export", None, format="fhir", query=str(request.query_params)[:300], returned=ids)
    return _fhir(body)


@router.get("/Observation", response_class=JSONResponse, responses=_RESPONSES)
def search_observations(request: Request, db: SessionDep, by: ReportReader, state: StateDep) -> JSONResponse:
    """Search: ``subject``/``patient``, ``code``, ``status``, ``derived-from``, ``date``."""
    body, ids = fhir_search.search_observations(db, _params(request), context(request, state))
    audit.record_read(db, by, "scan_export", None, format="fhir", query=str(request.query_params)[:300], returned=ids)
    return _fhir(body)


@router.get("/DiagnosticReport/{scan_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_diagnostic_report(
    scan_id: IdPath, request: Request, db: SessionDep, by: ReportReader, state: StateDep
) -> JSONResponse:
    """The scan's report; ``result`` references one Observation per angle, ``subject`` the Patient."""
    body = fhir.diagnostic_report(db, scan_id, context(request, state))
    audit.record_read(db, by, "scan_export", scan_id, format="fhir")
    return _fhir(body)


@router.get("/Observation/{observation_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_observation(
    observation_id: Annotated[str, Path(max_length=80, pattern=r"^[A-Za-z0-9.-]+$")],
    request: Request,
    db: SessionDep,
    by: ReportReader,
    state: StateDep,
) -> JSONResponse:
    body = fhir.observation(db, observation_id, context(request, state))
    audit.record_read(db, by, "scan_export", observation_id, format="fhir")
    return _fhir(body)


@router.get("/Patient/{patient_id}", response_class=JSONResponse, responses=_RESPONSES)
def get_patient(
    patient_id: IdPath, request: Request, db: SessionDep, by: ReportReader, state: StateDep
) -> JSONResponse:
    patient = patients.load(db, patient_id)
    audit.record_read(db, by, "patient", patient_id, format="fhir")
    return _fhir(fhir.patient_resource(patient, context(request, state)))
