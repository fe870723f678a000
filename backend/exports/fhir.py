"""A finished scan as FHIR R5 resources (``fhir.resources``): DiagnosticReport, one Observation per angle, Patient.

Codes: the report is LOINC 18748-4 "Diagnostic imaging study" in category v2-0074 RAD; a Cobb estimate is coded
SNOMED CT 285285000 "Cobb angle" beside SonoSpine's own code (it is an estimate from the ultrasound coronal image,
not a radiograph's Cobb angle); the spinous-process angle has no standard code and is in SonoSpine's code system
(``settings.fhir.code_system``, served as a CodeSystem resource). Values are UCUM degrees; the method is SNOMED CT
16310003 "Ultrasonography". A scan whose largest Cobb estimate is ≥ 10° gets the conclusion code SNOMED CT
298382003 "Scoliosis deformity of spine". The MRN's identifier system is the hospital's
(``settings.fhir.mrn_system``).

Status follows the review (``backend.services.reviews``): ``preliminary`` until a clinician signs, then ``final``,
and ``amended`` after an amendment; the signer is the report's ``resultsInterpreter``, the signing time its
``issued``. A curve's Cobb-equivalent and its 95 % interval, when the report gives them, are components of its
Cobb Observation.

A scan stopped after its sweep began and measured on what it recorded (``completeness.status`` ``partial``) is a
DiagnosticReport with status ``partial`` — its data are incomplete and stay so, signed or not (the signature is
still its ``resultsInterpreter``) — and its conclusion opens with what the sweep covered. An aborted scan with no
result is refused, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fhir.resources.diagnosticreport import DiagnosticReport
from fhir.resources.observation import Observation
from fhir.resources.patient import Patient as FhirPatient
from sqlalchemy import ColumnElement, and_, func, or_
from sqlalchemy.orm import Session

from backend.db.tables import Patient, ReviewStatus, Scan, ScanState, Sex
from backend.errors import Conflict, NotFound
from backend.exports.dicom import angle_summary
from backend.exports.report import CurveRecord, ScanReport, completeness_statement, parse_report
from backend.services import patients, reviews, scans
from backend.services.reviews import Verification

LOINC = "http://loinc.org"
SNOMED = "http://snomed.info/sct"
UCUM = "http://unitsofmeasure.org"
SCOLIOSIS_THRESHOLD_DEG = 10.0  # below this a lateral curvature is not called scoliosis
EXPORTABLE_STATES = (ScanState.done,)  # scans whose report is served as FHIR (and aborted ones with a partial result)
PARTIAL = "partial"  # DiagnosticReport.status of a result measured on part of the planned sweep
_GENDER = {Sex.female: "female", Sex.male: "male", Sex.other: "other", Sex.unknown: "unknown"}
# kind -> (local code, display, SNOMED CT coding or None)
_KINDS: dict[str, tuple[str, str, dict[str, str] | None]] = {
    "spa": ("spinous-process-angle", "Spinous process angle (ultrasound)", None),
    "cobb": (
        "cobb-angle-estimate",
        "Cobb angle estimate (ultrasound coronal image)",
        {"system": SNOMED, "code": "285285000", "display": "Cobb angle"},
    ),
}
EQUIVALENT_CODE = ("cobb-equivalent", "Cobb-equivalent angle (the estimate on the radiographic Cobb scale)")
INTERVAL_CODE = ("cobb-equivalent-ci95", "95 % prediction interval of the Cobb-equivalent angle")
ULTRASONOGRAPHY = {"system": SNOMED, "code": "16310003", "display": "Ultrasonography"}
REPORT_CODE = {"system": LOINC, "code": "18748-4", "display": "Diagnostic imaging study"}
LOCAL_CONCEPTS = (
    (_KINDS["spa"][0], _KINDS["spa"][1]),
    (_KINDS["cobb"][0], _KINDS["cobb"][1]),
    EQUIVALENT_CODE,
    INTERVAL_CODE,
)


@dataclass(frozen=True)
class FhirContext:
    """What every resource needs from outside the database: where it is served and the configured systems."""

    base_url: str  # e.g. "https://console.example.org" (no trailing slash)
    mrn_system: str
    code_system: str


def patient_resource(patient: Patient, ctx: FhirContext) -> dict[str, Any]:
    body = {
        "id": str(patient.id),
        "identifier": [{"system": ctx.mrn_system, "value": patient.mrn}],
        "name": [{"family": patient.family_name, "given": [patient.given_name]}],
        "gender": _GENDER[patient.sex],
        "birthDate": patient.birth_date.isoformat(),
    }
    return validated(FhirPatient, body)


def validated(model: Any, body: dict[str, Any]) -> dict[str, Any]:
    """Validate the whole resource (nested elements too) against the fhir.resources model, then serialise it."""
    resource = model.model_validate({"resourceType": model.get_resource_type(), **body})
    return resource.model_dump(mode="json", exclude_none=True)


def observation_id(scan_id: int, index: int, kind: str) -> str:
    return f"scan-{scan_id}-curve-{index}-{kind}"


def status_of(verification: Verification | None) -> str:
    return ReviewStatus.preliminary.value if verification is None else verification.status.value


def _degrees(value: float) -> dict[str, Any]:
    return {"value": round(value, 2), "unit": "°", "system": UCUM, "code": "deg"}


@dataclass(frozen=True)
class CobbEquivalent:
    deg: float
    low_deg: float
    high_deg: float


def cobb_equivalent(curve: CurveRecord) -> CobbEquivalent | None:
    """The curve's Cobb-equivalent with its 95 % interval, when the imaging gave one that contains its value."""
    value = curve.cobb_equivalent
    if value is None:
        return None
    low, high = value.ci95_deg
    return CobbEquivalent(value.deg, low, high) if low <= value.deg <= high else None


def _value_deg(curve: CurveRecord, kind: str) -> float | None:
    return curve.spa_deg if kind == "spa" else curve.cobb_estimate_deg


def _measured_kinds(curve: CurveRecord) -> list[str]:
    """The angles the imaging measured on this curve: one Observation each (an angle it could not measure has none)."""
    return [kind for kind in _KINDS if _value_deg(curve, kind) is not None]


def _observation(
    scan: Scan, curve: CurveRecord, index: int, kind: str, verification: Verification | None, ctx: FhirContext
) -> dict[str, Any]:
    code, display, standard = _KINDS[kind]
    value = _value_deg(curve, kind)
    assert value is not None, "only measured kinds become Observations (_measured_kinds)"
    codings = [{"system": ctx.code_system, "code": code, "display": display}]
    if standard is not None:
        codings.append(standard)
    body: dict[str, Any] = {
        "id": observation_id(scan.id, index, kind),
        "status": status_of(verification),
        "category": [
            {"coding": [{"system": "http://terminology.hl7.org/CodeSystem/observation-category", "code": "imaging"}]}
        ],
        "code": {"coding": codings, "text": display},
        "subject": {"reference": f"Patient/{scan.patient_id}"},
        "effectiveDateTime": (scan.started_at or scan.created_at).isoformat(),
        "method": {"coding": [ULTRASONOGRAPHY]},
        "valueQuantity": _degrees(value),
        "note": [{"text": f"curve {index} of the report (top to bottom): {curve.level_text}, convex {curve.convex}"}],
        "derivedFrom": [{"reference": f"DiagnosticReport/{scan.id}"}],
    }
    if verification is not None:
        body["issued"] = verification.signed_at.isoformat()
        body["performer"] = [{"display": _signer(verification)}]
    equivalent = cobb_equivalent(curve) if kind == "cobb" else None
    if equivalent is not None:
        body["component"] = [
            {
                "code": {
                    "coding": [{"system": ctx.code_system, "code": EQUIVALENT_CODE[0], "display": EQUIVALENT_CODE[1]}]
                },
                "valueQuantity": _degrees(equivalent.deg),
            },
            {
                "code": {
                    "coding": [{"system": ctx.code_system, "code": INTERVAL_CODE[0], "display": INTERVAL_CODE[1]}]
                },
                "valueRange": {"low": _degrees(equivalent.low_deg), "high": _degrees(equivalent.high_deg)},
            },
        ]
    return validated(Observation, body)


def _signer(v: Verification) -> str:
    return (
        f"{v.signed_by_name} ({v.signed_by_username})" if v.signed_by_name != v.signed_by_username else v.signed_by_name
    )


@dataclass(frozen=True)
class FinishedScan:
    scan: Scan
    report: ScanReport
    verification: Verification | None


def _completeness_status() -> ColumnElement[str]:
    """SQL: the report's ``completeness.status``; ``complete`` for reports written before it (whole sweeps)."""
    return func.coalesce(Scan.report[("completeness", "status")].as_string(), "complete")


def partial_result() -> ColumnElement[bool]:
    """SQL: the scan's result was measured on part of its planned sweep (it ended ``done`` after a Stop, or
    ``aborted``)."""
    return _completeness_status() == PARTIAL


def exportable() -> ColumnElement[bool]:
    """SQL: the scans served as FHIR DiagnosticReports: done, or aborted with a partial result; never one with no
    result."""
    ended = or_(Scan.state.in_(EXPORTABLE_STATES), and_(Scan.state == ScanState.aborted, partial_result()))
    return and_(ended, _completeness_status() != "none")


def finished(db: Session, scan_id: int) -> FinishedScan:
    scan = scans.load(db, scan_id, with_details=True)
    if scan.state not in EXPORTABLE_STATES and scan.state is not ScanState.aborted:
        raise Conflict(f"scan {scan_id} is {scan.state}; FHIR reports exist for scans that have ended")
    report = parse_report(scan_id, scan.report) if scan.report is not None or scan.state is ScanState.done else None
    if report is not None and not report.has_result:
        assert report.completeness is not None
        raise Conflict(f"scan {scan_id} has no result to report: {report.completeness.reason}")
    if scan.state is ScanState.aborted and (report is None or not report.is_partial):
        raise Conflict(
            f"scan {scan_id} was aborted ({scan.abort_reason or 'no reason recorded'}) and has no result to report"
        )
    assert report is not None
    return FinishedScan(scan, report, reviews.verification(db, scan_id))


def observations_of(found: FinishedScan, ctx: FhirContext) -> list[dict[str, Any]]:
    return [
        _observation(found.scan, curve, i, kind, found.verification, ctx)
        for i, curve in enumerate(found.report.curves, start=1)
        for kind in _measured_kinds(curve)
    ]


def observations(db: Session, scan_id: int, ctx: FhirContext) -> list[dict[str, Any]]:
    return observations_of(finished(db, scan_id), ctx)


def observation(db: Session, observation_id_: str, ctx: FhirContext) -> dict[str, Any]:
    parts = observation_id_.split("-")
    if len(parts) != 5 or parts[0] != "scan" or parts[2] != "curve" or parts[4] not in _KINDS:
        raise NotFound("Observation", observation_id_)
    try:
        scan_id, index = int(parts[1]), int(parts[3])
    except ValueError as e:
        raise NotFound("Observation", observation_id_) from e
    found = finished(db, scan_id)
    if not 1 <= index <= len(found.report.curves) or parts[4] not in _measured_kinds(found.report.curves[index - 1]):
        raise NotFound("Observation", observation_id_)
    return _observation(found.scan, found.report.curves[index - 1], index, parts[4], found.verification, ctx)


def report_resource(found: FinishedScan, ctx: FhirContext) -> dict[str, Any]:
    scan, report, verification = found.scan, found.report, found.verification
    results = [
        {"reference": f"Observation/{observation_id(scan.id, i, kind)}"}
        for i, curve in enumerate(report.curves, start=1)
        for kind in _measured_kinds(curve)
    ]
    measured = angle_summary(report)
    body: dict[str, Any] = {
        "id": str(scan.id),
        "status": PARTIAL if report.is_partial else status_of(verification),
        "category": [{"coding": [{"system": "http://terminology.hl7.org/CodeSystem/v2-0074", "code": "RAD"}]}],
        "code": {"coding": [REPORT_CODE], "text": "Robotic ultrasound scoliosis assessment"},
        "subject": {"reference": f"Patient/{scan.patient_id}"},
        "effectiveDateTime": (scan.started_at or scan.created_at).isoformat(),
        "issued": (scan.ended_at or scan.created_at).isoformat(),
        "result": results,
        "conclusion": measured,
    }
    if verification is not None:
        body["issued"] = verification.signed_at.isoformat()
        body["resultsInterpreter"] = [{"display": _signer(verification)}]
        if verification.conclusion:
            body["conclusion"] = f"{verification.conclusion}\nMeasured: {measured}"
        notes = [f"Signed by {_signer(verification)} on {verification.signed_at.isoformat()} (version "
                 f"{verification.version})."]  # fmt: skip
        if verification.amendment_reason:
            notes.append(f"Amended: {verification.amendment_reason}")
        body["note"] = [{"text": text} for text in notes]
    else:
        body["note"] = [{"text": "Preliminary: measured automatically, not yet signed by a clinician."}]
    if report.is_partial and report.completeness is not None:
        body["note"].insert(0, {"text": completeness_statement(report.completeness)})
    if report.max_cobb_estimate_deg is not None and report.max_cobb_estimate_deg >= SCOLIOSIS_THRESHOLD_DEG:
        snomed = {"system": SNOMED, "code": "298382003", "display": "Scoliosis deformity of spine"}
        body["conclusionCode"] = [{"coding": [snomed]}]
    if any(a.name == "coronal.png" for a in scan.artifacts):
        body["presentedForm"] = [
            {
                "contentType": "image/png",
                "url": f"{ctx.base_url}/api/v1/scans/{scan.id}/coronal.png",
                "title": "Coronal projection of the spine",
            }
        ]
    return validated(DiagnosticReport, body)


def diagnostic_report(db: Session, scan_id: int, ctx: FhirContext) -> dict[str, Any]:
    found = finished(db, scan_id)
    patients.load(db, found.scan.patient_id)
    return report_resource(found, ctx)
