"""FHIR search on the resources SonoSpine serves: ``Patient``, ``DiagnosticReport`` and ``Observation``.

Each resource has a fixed set of search parameters (``SEARCH_PARAMS``, also listed in the CapabilityStatement);
any other parameter is an error (``FhirSearchError`` → 400 OperationOutcome) rather than silently ignored, so a
hospital system never mistakes an unfiltered list for its answer. Results are a ``searchset`` Bundle, newest
first, paged by ``_count`` (≤ 100) and ``_offset`` with ``self``/``next``/``previous`` links.
"""

from __future__ import annotations

import datetime as dt
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlencode

from fhir.resources.bundle import Bundle
from sqlalchemy import Select, and_, func, or_, select
from sqlalchemy.orm import Session

from backend.db.tables import Patient, ReviewStatus, Scan, Sex
from backend.errors import BackendError
from backend.exports import fhir
from backend.exports.report import REPORT_SCHEMA
from backend.services import reviews

MAX_COUNT = 100
COMMON = {"_count": "number", "_offset": "number", "_format": "token"}
SEARCH_PARAMS: dict[str, dict[str, str]] = {
    "Patient": {
        "_id": "token",
        "identifier": "token",
        "family": "string",
        "given": "string",
        "name": "string",
        "birthdate": "date",
        "gender": "token",
    },
    "DiagnosticReport": {
        "_id": "token",
        "subject": "reference",
        "patient": "reference",
        "status": "token",
        "date": "date",
        "code": "token",
    },
    "Observation": {
        "subject": "reference",
        "patient": "reference",
        "status": "token",
        "code": "token",
        "derived-from": "reference",
        "date": "date",
    },
}
_DATE = re.compile(r"^(eq|ne|lt|gt|le|ge)?(\d{4}-\d{2}-\d{2})$")
_GENDERS = {s.value: s for s in Sex}


class FhirSearchError(BackendError):
    """A search the server can't honour: an unknown parameter, or a value in the wrong form."""

    status_code = 400
    code = "invalid_search"


@dataclass(frozen=True)
class Paging:
    count: int
    offset: int


def _single(params: Mapping[str, list[str]], name: str) -> str | None:
    values = params.get(name)
    if not values:
        return None
    if len(values) > 1:
        raise FhirSearchError(f"search parameter {name!r} is given {len(values)} times; give it once")
    return values[0]


def check_params(resource: str, params: Mapping[str, list[str]]) -> Paging:
    allowed = {**SEARCH_PARAMS[resource], **COMMON}
    unknown = sorted(set(params) - allowed.keys())
    if unknown:
        raise FhirSearchError(
            f"{resource} search does not support {unknown[0]!r}; supported: {', '.join(sorted(allowed))}"
        )
    fmt = _single(params, "_format")
    if fmt is not None and "json" not in fmt:
        raise FhirSearchError(f"_format={fmt!r}: this server answers in JSON only (application/fhir+json)")
    count = _number(params, "_count", 20, 1, MAX_COUNT)
    offset = _number(params, "_offset", 0, 0, 1_000_000)
    return Paging(count, offset)


def _number(params: Mapping[str, list[str]], name: str, default: int, low: int, high: int) -> int:
    text = _single(params, name)
    if text is None:
        return default
    if not text.isdigit() or not low <= int(text) <= high:
        raise FhirSearchError(f"{name}={text!r} must be a whole number from {low} to {high}")
    return int(text)


def _token(text: str) -> tuple[str | None, str]:
    """``system|code`` → (system, code); ``|code`` → ("", code); ``code`` → (None, code)."""
    if "|" in text:
        system, code = text.split("|", 1)
        return system, code
    return None, text


def _reference_id(name: str, text: str, resource: str) -> int:
    value = text.removeprefix(f"{resource}/")
    if not value.isdigit() or not 1 <= int(value) <= 2_147_483_647:
        raise FhirSearchError(f"{name}={text!r} must name a {resource}: '{resource}/<id>' or '<id>'")
    return int(value)


def _date_bounds(name: str, text: str) -> tuple[str, dt.datetime, dt.datetime]:
    match = _DATE.match(text)
    if match is None:
        raise FhirSearchError(f"{name}={text!r} must be a date YYYY-MM-DD with an optional prefix eq, ge, gt, le, lt")
    prefix = match.group(1) or "eq"
    try:
        day = dt.date.fromisoformat(match.group(2))
    except ValueError as e:
        raise FhirSearchError(f"{name}={text!r} is not a calendar date") from e
    start = dt.datetime(day.year, day.month, day.day, tzinfo=dt.UTC)
    return prefix, start, start + dt.timedelta(days=1)


def _date_condition(column: Any, name: str, text: str) -> Any:
    prefix, start, end = _date_bounds(name, text)
    return {
        "eq": (column >= start) & (column < end),
        "ne": (column < start) | (column >= end),
        "lt": column < start,
        "le": column < end,
        "gt": column >= end,
        "ge": column >= start,
    }[prefix]


def bundle(
    resource: str,
    entries: list[dict[str, Any]],
    total: int,
    paging: Paging,
    params: Mapping[str, list[str]],
    ctx: fhir.FhirContext,
) -> dict[str, Any]:
    base = f"{ctx.base_url}/api/v1/fhir/{resource}"

    def link(relation: str, offset: int) -> dict[str, str]:
        query = [(k, v) for k, values in params.items() if k not in ("_count", "_offset") for v in values]
        query += [("_count", str(paging.count)), ("_offset", str(offset))]
        return {"relation": relation, "url": f"{base}?{urlencode(query)}"}

    links = [link("self", paging.offset)]
    if paging.offset + paging.count < total:
        links.append(link("next", paging.offset + paging.count))
    if paging.offset > 0:
        links.append(link("previous", max(0, paging.offset - paging.count)))
    body = {
        "type": "searchset",
        "total": total,
        "link": links,
        "entry": [
            {
                "fullUrl": f"{ctx.base_url}/api/v1/fhir/{e['resourceType']}/{e['id']}",
                "resource": e,
                "search": {"mode": "match"},
            }
            for e in entries
        ],
    }
    return fhir.validated(Bundle, body)


# -- Patient ---------------------------------------------------------------------------------------------------------


def search_patients(
    db: Session, params: Mapping[str, list[str]], ctx: fhir.FhirContext
) -> tuple[dict[str, Any], list[int]]:
    paging = check_params("Patient", params)
    query: Select[Patient] = select(Patient)
    for value in params.get("_id", []):
        if not value.isdigit():
            raise FhirSearchError(f"_id={value!r} must be a Patient id (digits)")
        query = query.where(Patient.id == int(value))
    for value in params.get("identifier", []):
        system, code = _token(value)
        if system not in (None, "", ctx.mrn_system):
            query = query.where(Patient.id.is_(None))  # this server holds no identifiers of that system
        query = query.where(Patient.mrn == code)
    for name, columns in (
        ("family", (Patient.family_name,)),
        ("given", (Patient.given_name,)),
        ("name", (Patient.family_name, Patient.given_name)),
    ):
        for value in params.get(name, []):
            prefix = f"{value.lower()}%"  # FHIR string search: case-insensitive, starts with
            query = query.where(or_(*(func.lower(c).like(prefix) for c in columns)))
    for value in params.get("birthdate", []):
        prefix, start, _ = _date_bounds("birthdate", value)
        day = start.date()
        query = query.where(
            {
                "eq": Patient.birth_date == day,
                "ne": Patient.birth_date != day,
                "lt": Patient.birth_date < day,
                "le": Patient.birth_date <= day,
                "gt": Patient.birth_date > day,
                "ge": Patient.birth_date >= day,
            }[prefix]
        )
    for value in params.get("gender", []):
        _, code = _token(value)
        if code not in _GENDERS:
            raise FhirSearchError(f"gender={value!r} must be one of {', '.join(_GENDERS)}")
        query = query.where(Patient.sex == _GENDERS[code])
    total = db.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = db.scalars(query.order_by(Patient.id).limit(paging.count).offset(paging.offset)).all()
    entries = [fhir.patient_resource(p, ctx) for p in rows]
    return bundle("Patient", entries, total, paging, params, ctx), [p.id for p in rows]


# -- DiagnosticReport and Observation ------------------------------------------------------------------------------


def _report_query(params: Mapping[str, list[str]], ctx: fhir.FhirContext) -> Select[int]:
    current = reviews.current_versions()
    query = (
        select(Scan.id)
        .outerjoin(current, current.scan_id == Scan.id)
        .where(fhir.exportable(), Scan.report["schema"].as_string() == REPORT_SCHEMA)
    )
    for value in params.get("_id", []):
        if not value.isdigit():
            raise FhirSearchError(f"_id={value!r} must be a DiagnosticReport id (digits)")
        query = query.where(Scan.id == int(value))
    for name in ("subject", "patient"):
        for value in params.get(name, []):
            query = query.where(Scan.patient_id == _reference_id(name, value, "Patient"))
    for value in params.get("derived-from", []):
        query = query.where(Scan.id == _reference_id("derived-from", value, "DiagnosticReport"))
    for value in params.get("status", []):
        wanted = [_token(v)[1] for v in value.split(",")]
        known = [ReviewStatus.preliminary.value, ReviewStatus.final.value, ReviewStatus.amended.value, fhir.PARTIAL]
        bad = [w for w in wanted if w not in known]
        if bad:
            raise FhirSearchError(f"status={bad[0]!r}: reports here are {', '.join(known)}")
        conditions = []
        whole = ~fhir.partial_result()  # a partial result's status is partial, whatever its review
        for w in wanted:
            if w == fhir.PARTIAL:
                conditions.append(fhir.partial_result())
            else:
                review = current.id.is_(None) if w == "preliminary" else current.status == ReviewStatus(w)
                conditions.append(and_(whole, review))
        query = query.where(or_(*conditions))
    for value in params.get("date", []):
        query = query.where(_date_condition(func.coalesce(Scan.started_at, Scan.created_at), "date", value))
    return query


def _code_matches(value: str, codings: list[tuple[str, str]]) -> bool:
    return any(
        any(code == c and (system is None or system == s) for s, c in codings)
        for system, code in (_token(v) for v in value.split(","))
    )


def search_reports(
    db: Session, params: Mapping[str, list[str]], ctx: fhir.FhirContext
) -> tuple[dict[str, Any], list[int]]:
    paging = check_params("DiagnosticReport", params)
    query = _report_query(params, ctx)
    for value in params.get("code", []):
        if not _code_matches(value, [(fhir.LOINC, "18748-4")]):
            query = query.where(Scan.id.is_(None))  # every report here is LOINC 18748-4
    total = db.scalar(select(func.count()).select_from(query.subquery())) or 0
    ids = list(db.scalars(query.order_by(Scan.id.desc()).limit(paging.count).offset(paging.offset)))
    entries = [fhir.report_resource(fhir.finished(db, scan_id), ctx) for scan_id in ids]
    return bundle("DiagnosticReport", entries, total, paging, params, ctx), ids


MAX_OBSERVATION_SCANS = 500


def search_observations(
    db: Session, params: Mapping[str, list[str]], ctx: fhir.FhirContext
) -> tuple[dict[str, Any], list[int]]:
    paging = check_params("Observation", params)
    ids = list(db.scalars(_report_query(params, ctx).order_by(Scan.id.desc()).limit(MAX_OBSERVATION_SCANS)))
    matches: list[dict[str, Any]] = []
    for scan_id in ids:
        for resource in fhir.observations_of(fhir.finished(db, scan_id), ctx):
            codings = [(c["system"], c["code"]) for c in resource["code"]["coding"]]
            if all(_code_matches(value, codings) for value in params.get("code", [])):
                matches.append(resource)
    page = matches[paging.offset : paging.offset + paging.count]
    return bundle("Observation", page, len(matches), paging, params, ctx), ids
