"""What the FHIR endpoint offers, as FHIR says it: the CapabilityStatement (``/fhir/metadata``) and SonoSpine's
own CodeSystem (the codes no standard system has)."""

from __future__ import annotations

from typing import Any

from fhir.resources.capabilitystatement import CapabilityStatement
from fhir.resources.codesystem import CodeSystem

from backend.exports import fhir
from backend.exports.fhir_search import COMMON, SEARCH_PARAMS

SOFTWARE_VERSION = "1.0.0"
CODE_SYSTEM_ID = "sonospine-measurement"
_DOCS = {
    "_id": "the resource's id",
    "identifier": "the MRN: 'system|value', '|value' or 'value' (system: the configured MRN system)",
    "family": "family name starts with (case-insensitive)",
    "given": "given name starts with (case-insensitive)",
    "name": "family or given name starts with (case-insensitive)",
    "birthdate": "birth date, YYYY-MM-DD with an optional prefix eq, ne, lt, le, gt, ge",
    "gender": "female, male, other or unknown",
    "subject": "the patient: 'Patient/<id>' or '<id>'",
    "patient": "the patient: 'Patient/<id>' or '<id>'",
    "status": "preliminary (not signed), final (signed) or amended; several separated by commas",
    "date": "scan date, YYYY-MM-DD with an optional prefix eq, ne, lt, le, gt, ge",
    "code": "'system|code' or 'code'; several separated by commas",
    "derived-from": "the DiagnosticReport: 'DiagnosticReport/<id>' or '<id>'",
}


def _resource(kind: str) -> dict[str, Any]:
    return {
        "type": kind,
        "interaction": [{"code": "read"}, {"code": "search-type"}],
        "searchParam": [
            {"name": name, "type": kind_, "documentation": _DOCS.get(name, name)}
            for name, kind_ in SEARCH_PARAMS[kind].items()
        ],
    }


def capability_statement(ctx: fhir.FhirContext, date: str) -> dict[str, Any]:
    body = {
        "status": "active",
        "date": date,
        "kind": "instance",
        "name": "SonoSpineFhirServer",
        "title": "SonoSpine FHIR R5 endpoint",
        "software": {"name": "SonoSpine", "version": SOFTWARE_VERSION},
        "implementation": {
            "description": "Robotic ultrasound scoliosis reports: DiagnosticReport, Observation (angles), Patient",
            "url": f"{ctx.base_url}/api/v1/fhir",
        },
        "fhirVersion": "5.0.0",
        "format": ["application/fhir+json", "json"],
        "rest": [
            {
                "mode": "server",
                "documentation": "Paging: "
                + ", ".join(f"{k} ({v})" for k, v in COMMON.items())
                + ". Unknown search parameters are refused (400, OperationOutcome).",
                "security": {
                    "service": [
                        {"coding": [{"system": "http://hl7.org/fhir/restful-security-service", "code": "OAuth"}]}
                    ],
                    "description": "Bearer token from POST /api/v1/auth/token; roles admin, clinician, integration",
                },
                "resource": [
                    _resource("Patient"),
                    _resource("DiagnosticReport"),
                    _resource("Observation"),
                    {"type": "CodeSystem", "interaction": [{"code": "read"}]},
                ],
            }
        ],
    }
    return fhir.validated(CapabilityStatement, body)


def code_system(ctx: fhir.FhirContext) -> dict[str, Any]:
    body = {
        "id": CODE_SYSTEM_ID,
        "url": ctx.code_system,
        "name": "SonoSpineMeasurement",
        "title": "SonoSpine measurements of the ultrasound coronal image",
        "status": "active",
        "content": "complete",
        "caseSensitive": True,
        "concept": [{"code": code, "display": display} for code, display in fhir.LOCAL_CONCEPTS],
    }
    return fhir.validated(CodeSystem, body)
