"""Review and sign-off: preliminary until a clinician signs; an amendment with a reason adds a version and keeps
the old one; other roles, a missing reason or a second sign-off are refused (4xx, audited, nothing changed); the
exports carry the state (FHIR status, PDF reader and time, the SR's verification for the DICOM export)."""

from __future__ import annotations

from fastapi.testclient import TestClient
from fhir.resources.diagnosticreport import DiagnosticReport
from fhir.resources.observation import Observation

from backend.api.state import AppState
from backend.db.tables import ReviewStatus, Role
from backend.services import reviews
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import REPORT, finish_scan
from tests.backend.helpers import create_scan
from tests.backend.test_pdf_export import pdf_text


def _done(client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]) -> int:
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    finish_scan(state, scan_id)
    return scan_id


def _refusals(client: TestClient, admin: dict[str, str], scan_id: int) -> list[dict]:  # type: ignore[type-arg]
    page = client.get("/api/v1/audit", params={"outcome": "refused", "resource": "scans"}, headers=admin).json()
    return [e for e in page["items"] if e["resource_id"] == str(scan_id)]


def test_a_report_is_preliminary_until_a_clinician_signs_it_then_amendments_keep_the_old_version(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    scan_id = _done(client, state, seeded, actors)
    review = client.get(f"/api/v1/scans/{scan_id}/review", headers=clinician).json()
    assert review["status"] == "preliminary" and review["signable"] and review["versions"] == []

    signed = client.post(
        f"/api/v1/scans/{scan_id}/review/sign", json={"conclusion": "Right thoracic curve."}, headers=clinician
    )
    assert signed.status_code == 200, signed.text
    first = signed.json()
    assert first["status"] == "final" and first["current"]["version"] == 1
    assert first["current"]["signed_by_id"] == actors[Role.clinician].user_id
    assert first["current"]["report_sha256"] == reviews.report_sha256(REPORT)

    amended = client.post(
        f"/api/v1/scans/{scan_id}/review/amend",
        json={"conclusion": "Right thoracic curve; lumbar compensation.", "reason": "lumbar curve was missed"},
        headers=clinician,
    )
    assert amended.status_code == 200, amended.text
    body = amended.json()
    assert body["status"] == "amended" and [v["version"] for v in body["versions"]] == [2, 1]
    old = body["versions"][1]
    assert old == first["current"]  # the signed version is kept exactly as it was
    assert body["current"]["amendment_reason"] == "lumbar curve was missed"

    trail = client.get(
        "/api/v1/audit",
        params={"resource": "scan_review", "resource_id": str(scan_id)},
        headers=actors[Role.admin].headers,
    ).json()["items"]
    assert [e["action"] for e in trail if e["action"] in ("sign", "amend")] == ["amend", "sign"]


def test_refused_sign_offs_say_why_are_audited_and_change_nothing(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    admin, clinician = actors[Role.admin].headers, actors[Role.clinician].headers
    scan_id = _done(client, state, seeded, actors)
    url = f"/api/v1/scans/{scan_id}/review"
    for role in (Role.admin, Role.technician, Role.integration):
        response = client.post(f"{url}/sign", json={}, headers=actors[role].headers)
        assert response.status_code == 403 and "clinician" in response.json()["detail"], response.text
    early = client.post(f"{url}/amend", json={"conclusion": "x", "reason": "typo fixed"}, headers=clinician)
    assert early.status_code == 409 and "sign it first" in early.json()["detail"]
    assert client.get(url, headers=clinician).json()["status"] == "preliminary"

    assert client.post(f"{url}/sign", json={}, headers=clinician).status_code == 200
    again = client.post(f"{url}/sign", json={}, headers=clinician)
    assert again.status_code == 409 and "amend it with a reason" in again.json()["detail"]
    for reason in ("", "  ", "ok"):
        response = client.post(f"{url}/amend", json={"conclusion": "changed", "reason": reason}, headers=clinician)
        assert response.status_code == 422 and "needs its reason" in response.json()["detail"], response.text
    missing = client.post(f"{url}/amend", json={"conclusion": "changed"}, headers=clinician)
    assert missing.status_code == 422 and "reason" in missing.json()["detail"]
    assert [v["version"] for v in client.get(url, headers=clinician).json()["versions"]] == [1]  # nothing changed

    state.audit_sink.flush()
    refused = _refusals(client, admin, scan_id)
    statuses = sorted(e["detail"]["status"] for e in refused)
    assert statuses == [403, 403, 403, 409, 409, 422, 422, 422, 422], refused
    assert all(e["outcome"] == "refused" and e["detail"]["reason"] for e in refused)


def test_a_running_scan_cannot_be_signed(client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]) -> None:
    clinician = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, clinician)
    review = client.get(f"/api/v1/scans/{scan_id}/review", headers=clinician).json()
    assert review["status"] == "none" and not review["signable"] and "queued" in review["why_not"]
    response = client.post(f"/api/v1/scans/{scan_id}/review/sign", json={}, headers=clinician)
    assert response.status_code == 409 and "once the scan has ended" in response.json()["detail"]


def test_exports_carry_the_review_state(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician, integration = actors[Role.clinician].headers, actors[Role.integration].headers
    scan_id = _done(client, state, seeded, actors)
    pdf = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert "PRELIMINARY" in pdf and "not yet read and signed" in pdf
    with state.sessions() as db:
        assert reviews.verification(db, scan_id) is None

    client.post(f"/api/v1/scans/{scan_id}/review/sign", json={"conclusion": "Curve as measured."}, headers=clinician)
    with state.sessions() as db:
        v = reviews.verification(db, scan_id)
    assert v is not None and v.status == ReviewStatus.final and v.signed_by_name == "Test clinician"
    pdf = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert "FINAL" in pdf and "signed by Test clinician" in pdf and "Reading: Curve as measured." in pdf
    report = DiagnosticReport.model_validate(
        client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=integration).json()
    )
    assert report.status == "final" and report.resultsInterpreter[0].display.startswith("Test clinician")
    assert report.issued.isoformat().startswith(v.signed_at.isoformat()[:19])

    client.post(
        f"/api/v1/scans/{scan_id}/review/amend",
        json={"conclusion": "Curve as measured; see note.", "reason": "end vertebra corrected"},
        headers=clinician,
    )
    report = DiagnosticReport.model_validate(
        client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=integration).json()
    )
    assert report.status == "amended" and any("end vertebra corrected" in n.text for n in report.note)
    observation = Observation.model_validate(
        client.get(f"/api/v1/fhir/Observation/scan-{scan_id}-curve-1-cobb", headers=integration).json()
    )
    assert observation.status == "amended"
    pdf = pdf_text(client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician).content)
    assert "AMENDED (version 2)" in pdf and "Reason for the amendment: end vertebra corrected" in pdf
