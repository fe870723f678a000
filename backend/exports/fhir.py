"""A finished scan as FHIR R5 resources (``fhir.resources``): DiagnosticReport, one Observation per angle, Patient.

Codes: the report is LOINC 18748-4 "Diagnostic imaging study" in category v2-0074 RAD; the angles are in a
local code system (no standard code names a spinous-process angle or an ultrasound Cobb estimate), with the
value in UCUM degrees; a scan whose largest Cobb estimate is ≥ 10° gets the conclusion code SNOMED CT
298382003 "Scoliosis deformity of spine". Sites should map the local codes in their terminology server.
"""

from __future__ import annotations

from typing import Any

from fhir.resources.diagnosticreport import DiagnosticReport
from fhir.resources.observation import Observation
from fhir.resources.patient import Patient as FhirPatient
from sqlalchemy.orm import Session

from backend.db.tables import Patient, Scan, ScanState, Sex
from backend.errors import Conflict, NotFound
from backend.exports.dicom import angle_summary
from backend.exports.report import Curve, ScanReport, parse_report
from backend.services import patients, scans

MEASUREMENT_SYSTEM = "https://sonospine.example/fhir/CodeSystem/measurement"
MRN_SYSTEM = "https://sonospine.example/fhir/NamingSystem/mrn"
UCUM = "http://unitsofmeasure.org"
SCOLIOSIS_THRESHOLD_DEG = 10.0  # below this a lateral curvature is not called scoliosis
_GENDER = {Sex.female: "female", Sex.male: "male", Sex.other: "other", Sex.unknown: "unknown"}
_KINDS = {
    "spa": ("spinous-process-angle", "Spinous process angle (ultrasound)"),
    "cobb": ("cobb-angle-estimate", "Cobb angle estimate (ultrasound coronal image)"),
}


def patient_resource(patient: Patient) -> dict[str, Any]:
    body = {
        "id": str(patient.id),
        "identifier": [{"system": MRN_SYSTEM, "value": patient.mrn}],
        "name": [{"family": patient.family_name, "given": [patient.given_name]}],
        "gender": _GENDER[patient.sex],
        "birthDate": patient.birth_date.isoformat(),
    }
    return _validated(FhirPatient, body)


def _validated(model: Any, body: dict[str, Any]) -> dict[str, Any]:
    """Validate the whole resource (nested elements too) against the fhir.resources model, then serialise it."""
    resource = model.model_validate({"resourceType": model.get_resource_type(), **body})
    return resource.model_dump(mode="json", exclude_none=True)  # type: ignore[no-any-return]


def _observation_id(scan_id: int, index: int, kind: str) -> str:
    return f"scan-{scan_id}-curve-{index}-{kind}"


def _observation(scan: Scan, curve: Curve, index: int, kind: str) -> dict[str, Any]:
    code, display = _KINDS[kind]
    value = curve.spa_deg if kind == "spa" else curve.cobb_estimate_deg
    body = {
        "id": _observation_id(scan.id, index, kind),
        "status": "final",
        "category": [
            {"coding": [{"system": "http://terminology.hl7.org/CodeSystem/observation-category", "code": "imaging"}]}
        ],
        "code": {"coding": [{"system": MEASUREMENT_SYSTEM, "code": code, "display": display}], "text": display},
        "subject": {"reference": f"Patient/{scan.patient_id}"},
        "effectiveDateTime": (scan.ended_at or scan.created_at).isoformat(),
        "valueQuantity": {"value": round(value, 2), "unit": "°", "system": UCUM, "code": "deg"},
        "note": [{"text": f"curve {index} of the report (top to bottom): {curve.level_text}, convex {curve.convex}"}],
        "derivedFrom": [{"reference": f"DiagnosticReport/{scan.id}"}],
    }
    return _validated(Observation, body)


def _finished(db: Session, scan_id: int) -> tuple[Scan, ScanReport]:
    scan = scans.load(db, scan_id, with_details=True)
    if scan.state != ScanState.done:
        raise Conflict(f"scan {scan_id} is {scan.state}; FHIR reports exist for finished (done) scans only")
    return scan, parse_report(scan_id, scan.report)


def observations(db: Session, scan_id: int) -> list[dict[str, Any]]:
    scan, report = _finished(db, scan_id)
    return [
        _observation(scan, curve, i, kind) for i, curve in enumerate(report.curves, start=1) for kind in ("spa", "cobb")
    ]


def observation(db: Session, observation_id: str) -> dict[str, Any]:
    parts = observation_id.split("-")
    if len(parts) != 5 or parts[0] != "scan" or parts[2] != "curve" or parts[4] not in _KINDS:
        raise NotFound("Observation", observation_id)
    try:
        scan_id, index = int(parts[1]), int(parts[3])
    except ValueError as e:
        raise NotFound("Observation", observation_id) from e
    scan, report = _finished(db, scan_id)
    if not 1 <= index <= len(report.curves):
        raise NotFound("Observation", observation_id)
    return _observation(scan, report.curves[index - 1], index, parts[4])


def diagnostic_report(db: Session, scan_id: int, base_url: str) -> dict[str, Any]:
    scan, report = _finished(db, scan_id)
    patients.load(db, scan.patient_id)
    results = [
        {"reference": f"Observation/{_observation_id(scan.id, i, kind)}"}
        for i in range(1, len(report.curves) + 1)
        for kind in ("spa", "cobb")
    ]
    body: dict[str, Any] = {
        "id": str(scan.id),
        "status": "final",
        "category": [{"coding": [{"system": "http://terminology.hl7.org/CodeSystem/v2-0074", "code": "RAD"}]}],
        "code": {
            "coding": [{"system": "http://loinc.org", "code": "18748-4", "display": "Diagnostic imaging study"}],
            "text": "Robotic ultrasound scoliosis assessment",
        },
        "subject": {"reference": f"Patient/{scan.patient_id}"},
        "effectiveDateTime": (scan.started_at or scan.created_at).isoformat(),
        "issued": (scan.ended_at or scan.created_at).isoformat(),
        "result": results,
        "conclusion": angle_summary(report),
    }
    if report.max_cobb_estimate_deg is not None and report.max_cobb_estimate_deg >= SCOLIOSIS_THRESHOLD_DEG:
        snomed = {"system": "http://snomed.info/sct", "code": "298382003", "display": "Scoliosis deformity of spine"}
        body["conclusionCode"] = [{"coding": [snomed]}]
    if any(a.name == "coronal.png" for a in scan.artifacts):
        body["presentedForm"] = [
            {
                "contentType": "image/png",
                "url": f"{base_url}/api/v1/scans/{scan.id}/coronal.png",
                "title": "Coronal projection of the spine",
            }
        ]
    return _validated(DiagnosticReport, body)
