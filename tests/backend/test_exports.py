"""DICOM and FHIR exports of a finished scan, validated by dciodvfy (dicom3tools) and by fhir.resources."""

from __future__ import annotations

import io
import shutil
import subprocess
from pathlib import Path

import pydicom
import pytest
from fastapi.testclient import TestClient
from fhir.resources.diagnosticreport import DiagnosticReport
from fhir.resources.observation import Observation
from fhir.resources.patient import Patient as FhirPatient

from backend.api.state import AppState
from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import REPORT, coronal_png, finish_scan
from tests.backend.helpers import create_scan

DCIODVFY = shutil.which("dciodvfy")


@pytest.fixture
def done_scan(client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]) -> int:
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    finish_scan(state, scan_id)
    return scan_id


@pytest.fixture
def integration(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.integration].headers


def _dicom(client: TestClient, url: str, headers: dict[str, str]) -> pydicom.Dataset:
    response = client.get(url, headers=headers)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/dicom"
    return pydicom.dcmread(io.BytesIO(response.content))


def test_secondary_capture_has_image_spacing_and_angles(
    client: TestClient, done_scan: int, integration: dict[str, str]
) -> None:
    ds = _dicom(client, f"/api/v1/scans/{done_scan}/export/dicom", integration)
    assert ds.SOPClassUID == "1.2.840.10008.5.1.4.1.1.7"
    assert ds.file_meta.MediaStorageSOPInstanceUID == ds.SOPInstanceUID
    assert (ds.Rows, ds.Columns) == (120, 80)
    assert [float(v) for v in ds.PixelSpacing] == [0.5, 0.5]
    assert ds.PhotometricInterpretation == "MONOCHROME2" and ds.BitsAllocated == 8
    assert ds.pixel_array.shape == (120, 80)
    assert str(ds.PatientName) == "Doe^Jane" and ds.PatientID == "MRN-0001" and ds.PatientSex == "F"
    assert "T5–T12 convex right: SPA 21.4 deg, Cobb estimate 28.7 deg" in ds.ImageComments
    assert "T12–L4 convex left" in ds.ImageComments


def _num_items(item: pydicom.Dataset, group: str = "") -> list[tuple[str, str, float]]:
    """(group's tracking identifier, concept code, value) of every NUM item under ``item``, depth first."""
    found = []
    for child in item.get("ContentSequence", []):
        name = child.ConceptNameCodeSequence[0]
        here = group
        if child.ValueType == "TEXT" and name.CodeValue == "112039":  # Tracking Identifier
            here = child.TextValue
        if child.ValueType == "NUM":
            found.append((group, name.CodeValue, float(child.MeasuredValueSequence[0].NumericValue)))
        if child.ValueType == "CONTAINER":
            tracking = [
                c.TextValue
                for c in child.get("ContentSequence", [])
                if c.ValueType == "TEXT" and c.ConceptNameCodeSequence[0].CodeValue == "112039"
            ]
            found.extend(_num_items(child, tracking[0] if tracking else here))
    return found


def test_structured_report_carries_each_angle_and_references_the_image(
    client: TestClient, done_scan: int, integration: dict[str, str]
) -> None:
    image = _dicom(client, f"/api/v1/scans/{done_scan}/export/dicom", integration)
    sr = _dicom(client, f"/api/v1/scans/{done_scan}/export/dicom-sr", integration)
    assert sr.SOPClassUID == "1.2.840.10008.5.1.4.1.1.88.33" and sr.StudyInstanceUID == image.StudyInstanceUID
    referenced = sr.CurrentRequestedProcedureEvidenceSequence[0].ReferencedSeriesSequence[0].ReferencedSOPSequence[0]
    assert referenced.ReferencedSOPInstanceUID == image.SOPInstanceUID
    # TID 1500: one measurement group per curve; Cobb angle is SNOMED CT 285285000 (the Cobb estimate here, since
    # this report carries no Cobb-equivalent), the SPA and the tilt-based estimate under local codes
    assert sr.ContentTemplateSequence[0].TemplateIdentifier == "1500"
    numbers = {(group.split(":")[0], code): value for group, code, value in _num_items(sr)}
    assert numbers == {
        ("curve 1", "285285000"): 28.7,
        ("curve 1", "SPA"): 21.4,
        ("curve 1", "COBB-TILT"): 28.7,
        ("curve 2", "285285000"): 19.9,
        ("curve 2", "SPA"): 14.2,
        ("curve 2", "COBB-TILT"): 19.9,
    }


def test_exports_are_deterministic(client: TestClient, done_scan: int, integration: dict[str, str]) -> None:
    first = _dicom(client, f"/api/v1/scans/{done_scan}/export/dicom", integration)
    second = _dicom(client, f"/api/v1/scans/{done_scan}/export/dicom", integration)
    assert first.SOPInstanceUID == second.SOPInstanceUID and first.StudyInstanceUID == second.StudyInstanceUID


@pytest.mark.skipif(DCIODVFY is None, reason="dciodvfy (Debian dicom3tools) not installed; `make dicom3tools`")
@pytest.mark.parametrize("kind", ["dicom", "dicom-sr"])
def test_dciodvfy_finds_no_error(
    client: TestClient, done_scan: int, integration: dict[str, str], tmp_path: Path, kind: str
) -> None:
    response = client.get(f"/api/v1/scans/{done_scan}/export/{kind}", headers=integration)
    path = tmp_path / f"{kind}.dcm"
    path.write_bytes(response.content)
    result = subprocess.run([DCIODVFY, str(path)], capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    errors = [line for line in output.splitlines() if line.startswith("Error")]
    assert not errors, output


def test_pixel_spacing_from_the_png_when_the_report_has_none(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    report = {**REPORT, "coronal": None}
    with_dpi = create_scan(client, seeded, headers)
    finish_scan(state, with_dpi, report=report, png=coronal_png(dpi=25.4 / 0.4))
    ds = _dicom(client, f"/api/v1/scans/{with_dpi}/export/dicom", headers)
    assert [round(float(v), 4) for v in ds.PixelSpacing] == [0.4, 0.4]
    without = create_scan(client, seeded, headers)
    finish_scan(state, without, report=report, png=coronal_png())
    response = client.get(f"/api/v1/scans/{without}/export/dicom", headers=headers)
    assert response.status_code == 409 and "pixel spacing is unknown" in response.json()["detail"]


def test_no_export_before_the_scan_is_done(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers)
    for url in (f"/api/v1/scans/{scan_id}/export/dicom", f"/api/v1/fhir/DiagnosticReport/{scan_id}"):
        response = client.get(url, headers=headers)
        assert response.status_code == 409, response.text


def test_fhir_report_observations_and_patient_are_valid(
    client: TestClient,
    done_scan: int,
    seeded: dict[str, int],
    integration: dict[str, str],
    actors: dict[Role, Actor],
) -> None:
    response = client.get(f"/api/v1/fhir/DiagnosticReport/{done_scan}", headers=integration)
    assert DiagnosticReport.model_validate(response.json()).status == "preliminary"  # until a clinician signs it
    signed = client.post(f"/api/v1/scans/{done_scan}/review/sign", json={}, headers=actors[Role.clinician].headers)
    assert signed.status_code == 200, signed.text
    response = client.get(f"/api/v1/fhir/DiagnosticReport/{done_scan}", headers=integration)
    assert response.status_code == 200 and response.headers["content-type"].startswith("application/fhir+json")
    report = DiagnosticReport.model_validate(response.json())
    assert report.status == "final" and report.subject.reference == f"Patient/{seeded['patient']}"
    assert report.code.coding[0].system == "http://loinc.org"
    assert report.conclusionCode[0].coding[0].code == "298382003"
    assert len(report.result) == 4
    assert report.presentedForm[0].url.endswith(f"/api/v1/scans/{done_scan}/coronal.png")
    values = {}
    for ref in report.result:
        obs_response = client.get(f"/api/v1/fhir/{ref.reference}", headers=integration)
        assert obs_response.status_code == 200, obs_response.text
        obs = Observation.model_validate(obs_response.json())
        assert obs.valueQuantity.code == "deg" and obs.valueQuantity.system == "http://unitsofmeasure.org"
        values[obs.code.coding[0].code, obs.id.split("-")[3]] = float(obs.valueQuantity.value)
    assert values == {
        ("spinous-process-angle", "1"): 21.4,
        ("cobb-angle-estimate", "1"): 28.7,
        ("spinous-process-angle", "2"): 14.2,
        ("cobb-angle-estimate", "2"): 19.9,
    }
    patient = FhirPatient.model_validate(
        client.get(f"/api/v1/fhir/Patient/{seeded['patient']}", headers=integration).json()
    )
    assert patient.identifier[0].value == "MRN-0001" and patient.gender == "female"


def test_fhir_unknown_ids_are_404(client: TestClient, done_scan: int, integration: dict[str, str]) -> None:
    for path in (
        "DiagnosticReport/999999",
        f"Observation/scan-{done_scan}-curve-9-spa",
        "Observation/nonsense",
        "Patient/999999",
    ):
        assert client.get(f"/api/v1/fhir/{path}", headers=integration).status_code == 404, path


def test_a_board_experiment_report_is_not_exported_as_curvature(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers)
    finish_scan(state, scan_id, report={"force_error_contact_max_n": 0.004})
    response = client.get(f"/api/v1/scans/{scan_id}/export/dicom", headers=headers)
    assert response.status_code == 409 and "sonospine.report/1" in response.json()["detail"]


def test_coronal_image_is_served(client: TestClient, done_scan: int, integration: dict[str, str]) -> None:
    response = client.get(f"/api/v1/scans/{done_scan}/coronal.png", headers=integration)
    assert response.status_code == 200 and response.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_sr_carries_the_cobb_equivalent_with_its_interval_levels_and_severity(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    report = {**REPORT, "curves": [dict(c) for c in REPORT["curves"]]}
    report["curves"][0]["cobb_equivalent"] = {
        "deg": 31.2,
        "ci95_deg": [27.0, 35.9],
        "category": "moderate",
        "model": "with_tilts",
    }
    scan_id = create_scan(client, seeded, headers)
    finish_scan(state, scan_id, report=report)
    sr = _dicom(client, f"/api/v1/scans/{scan_id}/export/dicom-sr", headers)
    groups = [
        item
        for container in sr.ContentSequence
        if container.ValueType == "CONTAINER"
        for item in container.get("ContentSequence", [])
        if item.ValueType == "CONTAINER"
    ]
    assert len(groups) == 2
    first = groups[0].ContentSequence
    cobb = next(i for i in first if i.ValueType == "NUM" and i.ConceptNameCodeSequence[0].CodeValue == "285285000")
    assert float(cobb.MeasuredValueSequence[0].NumericValue) == 31.2
    assert cobb.MeasuredValueSequence[0].MeasurementUnitsCodeSequence[0].CodeValue == "deg"
    uncertainty = {  # TID 310: SNOMED CT 371886008 / 371885007, "+/-, range of upper/lower measurement uncertainty"
        p.ConceptNameCodeSequence[0].CodeValue: float(p.MeasuredValueSequence[0].NumericValue)
        for p in cobb.ContentSequence
        if p.ValueType == "NUM"
    }
    assert uncertainty == {"371886008": 4.7, "371885007": 4.2}
    sites = {
        i.ConceptCodeSequence[0].CodeMeaning for i in first if i.ConceptNameCodeSequence[0].CodeValue == "363698007"
    }
    assert sites == {"T5 vertebra", "T12 vertebra"}
    severity = [i for i in first if i.ValueType == "CODE" and i.ConceptNameCodeSequence[0].CodeValue == "246112005"]
    assert severity[0].ConceptCodeSequence[0].CodeMeaning == "Moderate"


def test_an_angle_the_imaging_could_not_measure_is_left_out_never_written_as_a_number(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor], integration: dict[str, str]
) -> None:
    headers = actors[Role.clinician].headers
    report = {**REPORT, "curves": [dict(c) for c in REPORT["curves"]]}
    report["curves"][1]["spa_deg"] = None  # the report's schema allows it: no SPA on this curve
    scan_id = create_scan(client, seeded, headers)
    finish_scan(state, scan_id, report=report)
    fhir = DiagnosticReport.model_validate(
        client.get(f"/api/v1/fhir/DiagnosticReport/{scan_id}", headers=integration).json()
    )
    assert [r.reference.split("-", 2)[2] for r in fhir.result] == ["curve-1-spa", "curve-1-cobb", "curve-2-cobb"]
    missing = client.get(f"/api/v1/fhir/Observation/scan-{scan_id}-curve-2-spa", headers=integration)
    assert missing.status_code == 404
    sr = _dicom(client, f"/api/v1/scans/{scan_id}/export/dicom-sr", headers)
    groups = [
        item
        for container in sr.ContentSequence
        if container.ValueType == "CONTAINER"
        for item in container.get("ContentSequence", [])
        if item.ValueType == "CONTAINER"
    ]
    names = [
        {i.ConceptNameCodeSequence[0].CodeValue for i in g.ContentSequence if i.ValueType == "NUM"} for g in groups
    ]
    assert "SPA" in names[0] and "SPA" not in names[1] and "285285000" in names[1]
    dicom = _dicom(client, f"/api/v1/scans/{scan_id}/export/dicom", headers)
    assert "T12–L4 convex left: SPA not measured, Cobb estimate 19.9 deg" in dicom.ImageComments
