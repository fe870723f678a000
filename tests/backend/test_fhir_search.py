"""FHIR for integrators: search on Patient, DiagnosticReport and Observation (searchset Bundles that validate),
the CapabilityStatement at /fhir/metadata, the configured MRN system, standard codes, refused unknown parameters
(400 OperationOutcome), and the Cobb-equivalent with its interval as Observation components."""

from __future__ import annotations

import copy

from fastapi.testclient import TestClient
from fhir.resources.bundle import Bundle
from fhir.resources.capabilitystatement import CapabilityStatement
from fhir.resources.codesystem import CodeSystem
from fhir.resources.observation import Observation

from backend.api.state import AppState
from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import REPORT, finish_scan
from tests.backend.helpers import create_scan

FHIR = "/api/v1/fhir"


def _bundle(client: TestClient, path: str, params: dict[str, str], headers: dict[str, str]) -> Bundle:
    response = client.get(f"{FHIR}/{path}", params=params, headers=headers)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/fhir+json")
    bundle = Bundle.model_validate(response.json())
    assert bundle.type == "searchset"
    return bundle


def _ids(bundle: Bundle) -> list[str]:
    return [e.resource.id for e in bundle.entry or []]


def test_search_patients_reports_and_observations(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    hl7, clinician = actors[Role.integration].headers, actors[Role.clinician].headers
    pid = seeded["patient"]
    mrn_system = state.settings.fhir.mrn_system
    assert _ids(_bundle(client, "Patient", {"identifier": f"{mrn_system}|MRN-0001"}, hl7)) == [str(pid)]
    assert _ids(_bundle(client, "Patient", {"identifier": "MRN-0001"}, hl7)) == [str(pid)]
    assert _ids(_bundle(client, "Patient", {"identifier": "urn:other-hospital|MRN-0001"}, hl7)) == []
    assert _ids(_bundle(client, "Patient", {"family": "do", "gender": "female"}, hl7)) == [str(pid)]
    assert _ids(_bundle(client, "Patient", {"family": "oe"}, hl7)) == []  # "starts with", as FHIR string search
    patient = _bundle(client, "Patient", {"_id": str(pid)}, hl7).entry[0].resource
    assert patient.identifier[0].system == mrn_system

    plain = create_scan(client, seeded, clinician)
    finish_scan(state, plain)
    interval_report = copy.deepcopy(REPORT)
    interval_report["curves"][0]["cobb_equivalent"] = {
        "deg": 31.0,
        "ci95_deg": [26.9, 35.1],
        "category": "moderate",
        "model": "with_tilts",
    }
    signed = create_scan(client, seeded, clinician)
    finish_scan(state, signed, report=interval_report)
    client.post(f"/api/v1/scans/{signed}/review/sign", json={}, headers=clinician)
    create_scan(client, seeded, clinician)  # queued: no report, never listed

    reports = _bundle(client, "DiagnosticReport", {"subject": f"Patient/{pid}"}, hl7)
    assert _ids(reports) == [str(signed), str(plain)] and reports.total == 2
    assert [e.resource.status for e in reports.entry] == ["final", "preliminary"]
    assert _ids(_bundle(client, "DiagnosticReport", {"patient": str(pid), "status": "preliminary"}, hl7)) == [
        str(plain)
    ]
    assert _ids(_bundle(client, "DiagnosticReport", {"status": "final,amended"}, hl7)) == [str(signed)]
    assert _ids(_bundle(client, "DiagnosticReport", {"code": "http://loinc.org|18748-4"}, hl7)) == [
        str(signed),
        str(plain),
    ]
    assert _ids(_bundle(client, "DiagnosticReport", {"date": "lt2000-01-01"}, hl7)) == []
    paged = _bundle(client, "DiagnosticReport", {"subject": str(pid), "_count": "1"}, hl7)
    assert _ids(paged) == [str(signed)] and {link.relation for link in paged.link} == {"self", "next"}

    cobbs = _bundle(
        client, "Observation", {"subject": f"Patient/{pid}", "code": "http://snomed.info/sct|285285000"}, hl7
    )
    assert cobbs.total == 4  # two curves in each of two reports
    with_interval = Observation.model_validate(
        client.get(f"{FHIR}/Observation/scan-{signed}-curve-1-cobb", headers=hl7).json()
    )
    equivalent, interval = with_interval.component
    assert equivalent.code.coding[0].code == "cobb-equivalent" and float(equivalent.valueQuantity.value) == 31.0
    assert (float(interval.valueRange.low.value), float(interval.valueRange.high.value)) == (26.9, 35.1)
    assert float(with_interval.valueQuantity.value) == 28.7 and with_interval.status == "final"
    assert [c.code for c in with_interval.code.coding] == ["cobb-angle-estimate", "285285000"]
    assert with_interval.method.coding[0].code == "16310003"
    spa = _bundle(
        client, "Observation", {"derived-from": f"DiagnosticReport/{plain}", "code": "spinous-process-angle"}, hl7
    )
    assert _ids(spa) == [f"scan-{plain}-curve-1-spa", f"scan-{plain}-curve-2-spa"]


def test_unknown_search_parameters_are_refused_with_an_operation_outcome(
    client: TestClient, actors: dict[Role, Actor]
) -> None:
    hl7 = actors[Role.integration].headers
    for path, params, says in (
        ("Patient", {"mrn": "MRN-0001"}, "does not support 'mrn'"),
        ("DiagnosticReport", {"subject": "Practitioner/3"}, "must name a Patient"),
        ("DiagnosticReport", {"date": "2026-02-30"}, "not a calendar date"),
        ("DiagnosticReport", {"status": "signed"}, "preliminary, final, amended"),
        ("Observation", {"_count": "5000"}, "from 1 to 100"),
    ):
        response = client.get(f"{FHIR}/{path}", params=params, headers=hl7)
        assert response.status_code == 400, (path, params, response.text)
        body = response.json()
        assert body["resourceType"] == "OperationOutcome" and says in body["issue"][0]["diagnostics"], body
    assert client.get(f"{FHIR}/Patient/999999", headers=hl7).json()["resourceType"] == "OperationOutcome"


def test_the_capability_statement_lists_what_is_served(client: TestClient, actors: dict[Role, Actor]) -> None:
    response = client.get(f"{FHIR}/metadata")  # public, as FHIR clients expect
    assert response.status_code == 200
    statement = CapabilityStatement.model_validate(response.json())
    assert statement.fhirVersion == "5.0.0" and statement.kind == "instance"
    resources = {r.type: r for r in statement.rest[0].resource}
    assert set(resources) == {"Patient", "DiagnosticReport", "Observation", "CodeSystem"}
    assert {p.name for p in resources["Patient"].searchParam} >= {"identifier", "family", "birthdate"}
    assert {i.code for i in resources["DiagnosticReport"].interaction} == {"read", "search-type"}
    code_system = CodeSystem.model_validate(
        client.get(f"{FHIR}/CodeSystem/sonospine-measurement", headers=actors[Role.integration].headers).json()
    )
    assert {c.code for c in code_system.concept} == {
        "spinous-process-angle",
        "cobb-angle-estimate",
        "cobb-equivalent",
        "cobb-equivalent-ci95",
    }
