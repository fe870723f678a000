"""Exports of a scan stopped after its sweep began: a partial result says so in every format (DICOM SR Completion
Flag PARTIAL, FHIR DiagnosticReport status partial, a red statement in the PDF); an aborted scan with no result is
refused with the reason, and its PDF says why none could be made — never that the job "measures no curvature"."""

from __future__ import annotations

import io
from typing import Any

import pydicom
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import update

from backend.api.state import AppState
from backend.db.engine import session_scope
from backend.db.tables import Role, Scan
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import REPORT, finish_scan
from tests.backend.helpers import create_scan
from tests.backend.test_pdf_export import pdf_text

STOP = "stop pressed"
PARTIAL: dict[str, Any] = {
    **REPORT,
    "state": "aborted",
    "stop_reason": STOP,
    "completeness": {
        "status": "partial",
        "reason": f"the scan stopped after 285 of 500 mm: {STOP}",
        "planned_mm": 500.0,
        "swept_mm": 285.0,
        "share": 0.57,
        "levels_planned": ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "T10", "T11", "T12", "L1"],
        "levels_swept": ["T6", "T7", "T8", "T9", "T10", "T11", "T12", "L1"],
        "levels_method": "estimated from the marks",
    },
}
NO_RESULT: dict[str, Any] = {  # the scan's own fields, and no imaging
    **{k: v for k, v in REPORT.items() if k not in ("curves", "max_cobb_estimate_deg", "coronal", "artifacts")},
    "state": "aborted",
    "stop_reason": STOP,
    "completeness": {
        "status": "none",
        "reason": f"too few frames to reconstruct (4; at least 11) (the scan stopped: {STOP})",
        "planned_mm": 500.0,
        "swept_mm": 1.0,
        "share": 0.002,
    },
}
STATEMENT = "PARTIAL RESULT: 57% of the planned sweep, levels T6 to L1 (estimated from the marks)"


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


def _scan(client: TestClient, state: AppState, seeded: dict[str, int], headers: dict[str, str], **how: Any) -> int:
    scan_id = create_scan(client, seeded, headers)
    with session_scope(state.sessions) as db:
        db.execute(update(Scan).where(Scan.id == scan_id).values(job="scan"))
        db.commit()
    finish_scan(state, scan_id, **how)
    return scan_id


def test_a_partial_result_is_marked_in_the_sr_the_fhir_report_and_the_pdf(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = _scan(client, state, seeded, clinician, report=PARTIAL, reason=STOP)
    whole = _scan(client, state, seeded, clinician)
    assert client.get(f"/api/v1/scans/{scan_id}", headers=clinician).json()["state"] == "aborted"

    sr = pydicom.dcmread(io.BytesIO(client.get(f"/api/v1/scans/{scan_id}/export/dicom-sr", headers=clinician).content))
    assert sr.CompletionFlag == "PARTIAL" and sr.CompletionFlagDescription == STATEMENT[:64]
    whole_sr = client.get(f"/api/v1/scans/{whole}/export/dicom-sr", headers=clinician)
    assert pydicom.dcmread(io.BytesIO(whole_sr.content)).CompletionFlag == "COMPLETE"
    image = client.get(f"/api/v1/scans/{scan_id}/export/dicom", headers=clinician)
    assert STATEMENT in pydicom.dcmread(io.BytesIO(image.content)).ImageComments

    fhir = client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=clinician)
    assert fhir.status_code == 200, fhir.text
    body = fhir.json()
    assert body["status"] == "partial" and body["conclusion"].startswith(STATEMENT)
    assert body["note"][0]["text"].startswith(STATEMENT) and STOP in body["note"][0]["text"]
    assert client.get(f"/api/v1/fhir/DiagnosticReport/{whole}", headers=clinician).json()["status"] == "preliminary"
    signed = client.post(f"/api/v1/scans/{scan_id}/review/sign", json={}, headers=clinician)
    assert signed.status_code == 200, signed.text
    body = client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=clinician).json()
    assert body["status"] == "partial" and body["resultsInterpreter"], "signed, its data stay incomplete"

    def found(status: str) -> set[str]:
        bundle = client.get(f"/api/v1/fhir/DiagnosticReport?status={status}", headers=clinician).json()
        return {e["resource"]["id"] for e in bundle.get("entry", [])}

    assert str(scan_id) in found("partial") and str(whole) not in found("partial")
    assert str(scan_id) not in found("final") and str(whole) in found("preliminary")
    # a controlled Stop ends the scan "done", its result is partial all the same
    stopped = _scan(client, state, seeded, clinician, report=PARTIAL)
    assert client.get(f"/api/v1/scans/{stopped}", headers=clinician).json()["state"] == "done"
    assert client.get(f"/api/v1/fhir/DiagnosticReport/{stopped}", headers=clinician).json()["status"] == "partial"
    assert str(stopped) in found("partial") and str(stopped) not in found("preliminary")

    text = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert STATEMENT in text and STOP in text and "Curve 1: T5" in text
    assert "measures no curvature" not in text
    assert "PARTIAL" not in pdf_text(client.get(f"/api/v1/scans/{whole}/export/pdf", headers=clinician).content)


def test_an_aborted_scan_without_a_result_is_refused_with_the_reason_and_its_pdf_says_why(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = _scan(client, state, seeded, clinician, report=NO_RESULT, reason=STOP)
    for kind in ("dicom", "dicom-sr"):
        refused = client.get(f"/api/v1/scans/{scan_id}/export/{kind}", headers=clinician)
        assert refused.status_code == 409 and "too few frames" in refused.json()["detail"], refused.text
    refused = client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=clinician)
    assert refused.status_code == 409 and "too few frames" in refused.text and STOP in refused.text
    text = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert "NO RESULT could be made: too few frames" in text and "measures no curvature" not in text
    stopped = _scan(client, state, seeded, clinician, report=NO_RESULT)  # a Stop before enough frames: done
    refused = client.get(f"/api/v1/fhir/DiagnosticReport/{stopped}", headers=clinician)
    assert refused.status_code == 409 and "too few frames" in refused.text
    bundle = client.get("/api/v1/fhir/DiagnosticReport", headers=clinician).json()
    assert not {str(scan_id), str(stopped)} & {e["resource"]["id"] for e in bundle.get("entry", [])}


def test_a_scan_whose_worker_left_no_report_says_why_none_could_be_made(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    killed = "worker exited with code -9"
    scan_id = create_scan(client, seeded, clinician)
    with session_scope(state.sessions) as db:
        db.execute(update(Scan).where(Scan.id == scan_id).values(job="scan"))
        db.commit()
    finish_scan(state, scan_id, report={}, reason=killed)
    with session_scope(state.sessions) as db:  # the worker died: no report at all
        db.execute(update(Scan).where(Scan.id == scan_id).values(report=None))
        db.commit()
    text = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert "NO RESULT could be made: the scan ended without a report" in text and killed in text
    assert "measures no curvature" not in text
    refused = client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=clinician)
    assert refused.status_code == 409 and killed in refused.text
