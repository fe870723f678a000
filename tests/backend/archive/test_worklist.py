"""The day's worklist from a real Orthanc (Modality Worklists plugin) by C-FIND: entries listed, the patient
matched or created by ID, the order carried into the scan and its DICOM; bad entries refused with the field."""

from __future__ import annotations

import datetime as dt
import io

import pydicom
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from tests import orthanc
from tests.backend.archive.worklist_files import write_entry
from tests.backend.conftest import PATIENT, Actor
from tests.backend.exports_fixtures import finish_scan


def _worklist(client: TestClient, headers: dict[str, str], **params: str) -> list[dict]:
    response = client.get("/api/v1/modality-worklist", params=params, headers=headers)
    assert response.status_code == 200, response.text
    return response.json()  # type: ignore[no-any-return]


def test_todays_entries_create_or_match_the_patient_and_the_order_reaches_the_dicom(
    client: TestClient,
    state: AppState,
    seeded: dict[str, int],
    archive: orthanc.OrthancServer,
    actors: dict[Role, Actor],
) -> None:
    headers = actors[Role.clinician].headers
    study = write_entry(archive.worklists, "new", patient_id="MRN-7001", accession="ACC-2001")
    write_entry(archive.worklists, "known", patient_id=PATIENT["mrn"], patient_name="Doe^Jane", accession="ACC-2002")
    write_entry(archive.worklists, "tomorrow", patient_id="MRN-7003", date=dt.date.today() + dt.timedelta(days=1))
    write_entry(archive.worklists, "mri", patient_id="MRN-7004", modality="MR")
    entries = {e["accession_number"]: e for e in _worklist(client, headers)}
    assert set(entries) == {"ACC-2001", "ACC-2002"}  # today's, of this modality
    assert entries["ACC-2001"]["study_instance_uid"] == study and entries["ACC-2001"]["height_m"] == 1.58

    created = client.post("/api/v1/modality-worklist/patient", json={"entry": entries["ACC-2001"]}, headers=headers)
    assert created.status_code == 200, created.text
    assert created.json()["created"] is True and created.json()["accession_number"] == "ACC-2001"
    patient = client.get(f"/api/v1/patients/{created.json()['patient_id']}", headers=headers).json()
    assert (patient["mrn"], patient["family_name"], patient["given_name"]) == ("MRN-7001", "Roe", "Ann")
    assert (patient["height_cm"], patient["weight_kg"], patient["birth_date"]) == (158.0, 47.0, "2010-03-05")
    matched = client.post("/api/v1/modality-worklist/patient", json={"entry": entries["ACC-2002"]}, headers=headers)
    assert matched.status_code == 200 and matched.json() == {
        "patient_id": seeded["patient"],
        "created": False,
        "accession_number": "ACC-2002",
        "study_instance_uid": entries["ACC-2002"]["study_instance_uid"],
        "requested_procedure_id": "RP-2002",
    }

    order = created.json()
    scan = client.post(
        "/api/v1/scans",
        json={
            "patient_id": order["patient_id"],
            "robot_id": seeded["robot"],
            "target_force_n": 9.0,
            "accession_number": order["accession_number"],
            "study_instance_uid": order["study_instance_uid"],
            "requested_procedure_id": order["requested_procedure_id"],
        },
        headers=headers,
    )
    assert scan.status_code == 201, scan.text
    finish_scan(state, scan.json()["id"])
    image = pydicom.dcmread(
        io.BytesIO(client.get(f"/api/v1/scans/{scan.json()['id']}/export/dicom", headers=headers).content)
    )
    assert (image.AccessionNumber, image.StudyInstanceUID, image.PatientID) == ("ACC-2001", study, "MRN-7001")


def test_an_entry_without_a_patient_id_is_refused_and_nothing_is_created(
    client: TestClient, archive: orthanc.OrthancServer, actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    write_entry(archive.worklists, "anonymous", patient_id=None, accession="ACC-3001")
    write_entry(archive.worklists, "no-weight", patient_id="MRN-8002", weight_kg=None, accession="ACC-3002")
    entries = {e["accession_number"]: e for e in _worklist(client, headers)}
    before = client.get("/api/v1/patients", headers=headers).json()["total"]
    refused = client.post("/api/v1/modality-worklist/patient", json={"entry": entries["ACC-3001"]}, headers=headers)
    assert refused.status_code == 422 and "patient_id" in refused.json()["detail"]
    assert "no patient ID" in refused.json()["detail"]
    no_weight = client.post("/api/v1/modality-worklist/patient", json={"entry": entries["ACC-3002"]}, headers=headers)
    assert no_weight.status_code == 422 and "weight" in no_weight.json()["detail"]
    assert client.get("/api/v1/patients", headers=headers).json()["total"] == before


def test_a_worklist_that_does_not_answer_is_a_clear_503(
    client: TestClient, state: AppState, archive: orthanc.OrthancServer, actors: dict[Role, Actor]
) -> None:
    archive.stop()
    response = client.get("/api/v1/modality-worklist", headers=actors[Role.clinician].headers)
    assert response.status_code == 503 and "did not accept an association" in response.json()["detail"]
    state.settings.archive.worklist_host = None
    response = client.get("/api/v1/modality-worklist", headers=actors[Role.clinician].headers)
    assert response.status_code == 409 and "SONOSPINE_ARCHIVE__WORKLIST_HOST" in response.json()["detail"]
