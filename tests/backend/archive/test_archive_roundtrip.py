"""A finished scan sent to a real Orthanc by STOW-RS and read back with QIDO-RS / WADO-RS: every object is what
was sent, valid for dciodvfy, carries the order's accession number and study, and a correction supersedes it."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pydicom
import pytest
from dicomweb_client.api import DICOMwebClient
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.engine import session_scope
from backend.db.tables import ExportItem, Role
from backend.exports.dicom_sweep import frame_poses
from tests import orthanc
from tests.backend.archive.conftest import INSTITUTION, export_json, sweep_frames
from tests.backend.conftest import Actor
from tests.backend.helpers import wait_for

DCIODVFY = shutil.which("dciodvfy")
STUDY = "2.25.313374591024818327451270137265601238"
SOP_CLASSES = {
    "coronal": "1.2.840.10008.5.1.4.1.1.7",
    "sr": "1.2.840.10008.5.1.4.1.1.88.33",
    "sweep": "1.2.840.10008.5.1.4.1.1.3.1",
    "rejection": "1.2.840.10008.5.1.4.1.1.88.59",
}


def _export(client: TestClient, scan_id: int, headers: dict[str, str]) -> dict:
    response = client.post(f"/api/v1/scans/{scan_id}/export/archive", headers=headers)
    assert response.status_code == 202, response.text
    job_id = response.json()["id"]
    return wait_for(
        lambda: next(
            (j for j in export_json(client, scan_id, headers) if j["id"] == job_id and j["state"] == "sent"), None
        ),
        60,
        "the export to be sent",
    )


def _instances(archive: orthanc.OrthancServer) -> dict[str, pydicom.Dataset]:
    web = DICOMwebClient(url=archive.dicomweb_url)
    found = web.search_for_instances(study_instance_uid=STUDY)
    out = {}
    for item in found:
        meta = pydicom.Dataset.from_json(item)
        out[str(meta.SOPInstanceUID)] = web.retrieve_instance(STUDY, meta.SeriesInstanceUID, meta.SOPInstanceUID)
    return out


def _dciodvfy_errors(ds: pydicom.Dataset, path: Path) -> list[str]:
    ds.save_as(path, enforce_file_format=True)
    result = subprocess.run([DCIODVFY, str(path)], capture_output=True, text=True, timeout=120)  # type: ignore[list-item]
    return [line for line in (result.stdout + result.stderr).splitlines() if line.startswith("Error")]


@pytest.mark.skipif(DCIODVFY is None, reason="dciodvfy (Debian dicom3tools) not installed; `make dicom3tools`")
def test_round_trip_stores_every_object_once_and_reads_back_what_was_sent(
    client: TestClient, done_scan: int, archive: orthanc.OrthancServer, actors: dict[Role, Actor], tmp_path: Path
) -> None:
    headers = actors[Role.clinician].headers
    job = _export(client, done_scan, headers)
    assert job["attempts"] == 1 and job["last_error"] is None
    assert sorted(s["kind"] for s in job["stored"]) == ["coronal", "sr", "sweep"]
    stored = _instances(archive)
    assert set(stored) == {s["sop_instance_uid"] for s in job["stored"]}
    for ds in stored.values():  # the order and the hospital travel with every object
        assert ds.StudyInstanceUID == STUDY and ds.AccessionNumber == "ACC-7781"
        assert ds.PatientID == "MRN-0001" and str(ds.PatientName) == "Doe^Jane" and ds.InstitutionName == INSTITUTION
        assert ds.SOPInstanceUID.startswith("2.25.")
        assert not _dciodvfy_errors(ds, tmp_path / f"{ds.SOPInstanceUID}.dcm"), ds.SOPClassUID
    by_class = {str(ds.SOPClassUID): ds for ds in stored.values()}
    sweep = by_class[SOP_CLASSES["sweep"]]
    frames = sweep_frames()
    assert int(sweep.NumberOfFrames) == len(range(0, len(frames), 4)) and (sweep.Rows, sweep.Columns) == (120, 160)
    positions, orientations = frame_poses(sweep)
    first = frames.T_patient_probe[::4]
    # each frame's first pixel: the probe origin plus the image's corner offset, rotated with the probe
    corner = np.array([(0 - 79.5) * 0.5, 0.0, 0.25])
    expected = np.einsum("nij,j->ni", first[:, :3, :3], corner) + first[:, :3, 3] * 1000.0
    np.testing.assert_allclose(positions, expected, atol=1e-6)
    np.testing.assert_allclose(orientations[:, 3:], first[:, :3, 2], atol=1e-9)  # columns run into the patient
    sr = by_class[SOP_CLASSES["sr"]]
    cobb = [
        float(item.MeasuredValueSequence[0].NumericValue)
        for group in sr.ContentSequence
        if group.ValueType == "CONTAINER"
        for item in group.get("ContentSequence", [])
        if item.ValueType == "CONTAINER"
        for item in item.get("ContentSequence", [])
        if item.ValueType == "NUM" and item.ConceptNameCodeSequence[0].CodeValue == "285285000"
    ]
    assert sorted(cobb) == [19.9, 28.7]
    # exporting again sends nothing: every current instance is already in the archive
    again = _export(client, done_scan, headers)
    assert again["stored"] == [] and len(_instances(archive)) == 3


def test_a_corrected_patient_name_gives_new_instances_and_withdraws_the_old_ones(
    client: TestClient,
    done_scan: int,
    seeded: dict[str, int],
    archive: orthanc.OrthancServer,
    actors: dict[Role, Actor],
) -> None:
    headers = actors[Role.clinician].headers
    first = {s["kind"]: s["sop_instance_uid"] for s in _export(client, done_scan, headers)["stored"]}
    fixed = client.patch(f"/api/v1/patients/{seeded['patient']}", json={"family_name": "Doe-Smith"}, headers=headers)
    assert fixed.status_code == 200, fixed.text
    second = _export(client, done_scan, headers)
    renewed = {s["kind"]: s["sop_instance_uid"] for s in second["stored"] if s["kind"] != "rejection"}
    assert set(renewed) == {"coronal", "sr", "sweep"} and not set(renewed.values()) & set(first.values())
    notes = [s for s in second["stored"] if s["kind"] == "rejection"]
    assert len(notes) == 3
    stored = _instances(archive)
    assert len(stored) == 9  # 3 old, 3 new, 3 rejection notes
    rejected = {
        ref.ReferencedSOPInstanceUID
        for ds in stored.values()
        if ds.SOPClassUID == SOP_CLASSES["rejection"]
        for series in ds.CurrentRequestedProcedureEvidenceSequence[0].ReferencedSeriesSequence
        for ref in series.ReferencedSOPSequence
    }
    assert rejected == set(first.values())
    for ds in stored.values():
        if ds.SOPClassUID == SOP_CLASSES["rejection"]:
            assert ds.ConceptNameCodeSequence[0].CodeValue == "113001"
    new_sr = stored[renewed["sr"]]
    assert str(new_sr.PatientName) == "Doe-Smith^Jane"
    assert (
        new_sr.PredecessorDocumentsSequence[0]
        .ReferencedSeriesSequence[0]
        .ReferencedSOPSequence[0]
        .ReferencedSOPInstanceUID
        == first["sr"]
    )
    # the same content again: the same UIDs (the download too)
    image = pydicom.dcmread(
        __import__("io").BytesIO(client.get(f"/api/v1/scans/{done_scan}/export/dicom", headers=headers).content)
    )
    assert image.SOPInstanceUID == renewed["coronal"]


def test_an_archive_that_is_down_is_retried_until_it_has_everything_and_nothing_twice(
    client: TestClient, state: AppState, done_scan: int, archive: orthanc.OrthancServer, actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    archive.stop()
    response = client.post(f"/api/v1/scans/{done_scan}/export/archive", headers=headers)
    assert response.status_code == 202, response.text
    waiting = wait_for(
        lambda: next((j for j in export_json(client, done_scan, headers) if j["attempts"] >= 2), None),
        30,
        f"retries {export_json(client, done_scan, headers)}",
    )
    assert waiting["state"] in ("pending", "sending") and "did not answer" in waiting["last_error"]
    scan = client.get(f"/api/v1/scans/{done_scan}", headers=headers).json()
    assert scan["state"] == "done" and scan["report"]["curves"]  # the scan's own data untouched
    restarted = orthanc.start(
        Path(archive.worklists).parent, int(archive.http_url.rsplit(":", 1)[1]), archive.dicom_port
    )
    try:
        sent = wait_for(
            lambda: next((j for j in export_json(client, done_scan, headers) if j["state"] == "sent"), None),
            60,
            "the export after the archive came back",
        )
        assert sorted(s["kind"] for s in sent["stored"]) == ["coronal", "sr", "sweep"]
        assert len(_instances(restarted)) == 3
        with session_scope(state.sessions) as db:
            assert db.query(ExportItem).count() == 3
    finally:
        restarted.stop()


def test_an_archive_that_answers_with_an_error_fails_the_export_visibly(
    client: TestClient, state: AppState, done_scan: int, archive: orthanc.OrthancServer, actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    state.settings.archive.dicomweb_url = f"{archive.http_url}/no-such-dicom-web"
    response = client.post(f"/api/v1/scans/{done_scan}/export/archive", headers=headers)
    assert response.status_code == 202, response.text
    failed = wait_for(
        lambda: next((j for j in export_json(client, done_scan, headers) if j["state"] == "failed"), None),
        30,
        "the export to fail",
    )
    assert "HTTP 404" in failed["last_error"] and failed["attempts"] == 1 and failed["stored"] == []
    scan = client.get(f"/api/v1/scans/{done_scan}", headers=headers).json()
    assert scan["state"] == "done" and scan["report"]["curves"]


def test_an_object_the_archive_refuses_fails_visibly_and_a_retry_sends_only_what_is_missing(
    client: TestClient, done_scan: int, archive: orthanc.OrthancServer, actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    archive.refuse_larger_than(40_000)  # the sweep (~60 kB) is over this archive's limit, the image and SR are not
    response = client.post(f"/api/v1/scans/{done_scan}/export/archive", headers=headers)
    assert response.status_code == 202, response.text
    failed = wait_for(
        lambda: next((j for j in export_json(client, done_scan, headers) if j["state"] == "failed"), None),
        30,
        "the refused export",
    )
    assert "refused sweep" in failed["last_error"] and "HTTP 403" in failed["last_error"]
    assert sorted(s["kind"] for s in failed["stored"]) == ["coronal", "sr"]  # what the archive took is kept
    archive.refuse_larger_than(None)
    retried = client.post(f"/api/v1/exports/{failed['id']}/retry", headers=headers)
    assert retried.status_code == 202, retried.text
    sent = wait_for(
        lambda: next((j for j in export_json(client, done_scan, headers) if j["state"] == "sent"), None),
        30,
        "the retried export",
    )
    assert sent["id"] == failed["id"] and sorted(s["kind"] for s in sent["stored"]) == ["coronal", "sr", "sweep"]
    assert len(_instances(archive)) == 3
