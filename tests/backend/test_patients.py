from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import PATIENT, Actor


def test_create_and_read_derives_bmi(client: TestClient, admin: dict[str, str]) -> None:
    created = client.post("/api/v1/patients", json=PATIENT, headers=admin)
    assert created.status_code == 201, created.text
    body = client.get(f"/api/v1/patients/{created.json()['id']}", headers=admin).json()
    assert body["bmi"] == pytest.approx(52.0 / 1.6**2)
    assert body["mrn"] == "MRN-0001" and body["sex"] == "female"


def test_bmi_cannot_be_typed_in(client: TestClient, admin: dict[str, str]) -> None:
    response = client.post("/api/v1/patients", json={**PATIENT, "bmi": 22.0}, headers=admin)
    assert response.status_code == 422
    assert "bmi" in response.json()["detail"]


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"weight_kg": 0}, "weight_kg"),
        ({"weight_kg": -3}, "weight_kg"),
        ({"height_cm": 170.0, "weight_kg": 300.0}, "BMI 103.8"),
        ({"height_cm": 190.0, "weight_kg": 30.0}, "BMI 8.3"),
        ({"birth_date": "2999-01-01"}, "birth_date"),
        ({"mrn": "bad mrn with spaces"}, "mrn"),
        ({"family_name": "Do\x00e"}, "control character"),
        ({"height_cm": "NaN"}, "height_cm"),
    ],
)
def test_invalid_demographics_are_refused_with_the_reason(
    client: TestClient, admin: dict[str, str], change: dict[str, Any], needle: str
) -> None:
    response = client.post("/api/v1/patients", json={**PATIENT, **change}, headers=admin)
    assert response.status_code == 422, response.text
    assert needle in response.json()["detail"]


def test_duplicate_mrn_is_a_conflict(client: TestClient, admin: dict[str, str]) -> None:
    assert client.post("/api/v1/patients", json=PATIENT, headers=admin).status_code == 201
    response = client.post("/api/v1/patients", json={**PATIENT, "given_name": "Other"}, headers=admin)
    assert response.status_code == 409
    assert "MRN-0001" in response.json()["detail"]


def test_update_rechecks_bmi_against_stored_values(client: TestClient, admin: dict[str, str]) -> None:
    patient_id = client.post("/api/v1/patients", json=PATIENT, headers=admin).json()["id"]
    response = client.patch(f"/api/v1/patients/{patient_id}", json={"weight_kg": 250.0}, headers=admin)
    assert response.status_code == 422
    assert "BMI 97.7" in response.json()["detail"]
    ok = client.patch(f"/api/v1/patients/{patient_id}", json={"weight_kg": 60.0}, headers=admin)
    assert ok.status_code == 200 and ok.json()["bmi"] == pytest.approx(60 / 1.6**2)


def test_unknown_patient_is_404_with_a_message(client: TestClient, admin: dict[str, str]) -> None:
    response = client.get("/api/v1/patients/424242", headers=admin)
    assert response.status_code == 404
    assert response.json()["detail"] == "patient 424242 does not exist"


def test_search_by_name_or_mrn(client: TestClient, admin: dict[str, str]) -> None:
    client.post("/api/v1/patients", json=PATIENT, headers=admin)
    client.post("/api/v1/patients", json={**PATIENT, "mrn": "X-2", "family_name": "Smith"}, headers=admin)
    assert [p["mrn"] for p in client.get("/api/v1/patients?q=smi", headers=admin).json()["items"]] == ["X-2"]
    assert client.get("/api/v1/patients?q=mrn-0", headers=admin).json()["total"] == 1
    assert client.get("/api/v1/patients", headers=admin).json()["total"] == 2


def test_reads_of_patient_data_are_audited(client: TestClient, actors: dict[Role, Actor]) -> None:
    clinician, admin = actors[Role.clinician], actors[Role.admin]
    patient_id = client.post("/api/v1/patients", json=PATIENT, headers=clinician.headers).json()["id"]
    client.get(f"/api/v1/patients/{patient_id}", headers=clinician.headers)
    events = client.get(f"/api/v1/audit?resource=patient&resource_id={patient_id}", headers=admin.headers).json()
    actions = [(e["action"], e["user_id"]) for e in events["items"]]
    assert ("read", clinician.user_id) in actions and ("create", clinician.user_id) in actions


def test_force_proposal_follows_the_bmi(client: TestClient, seeded: dict[str, int], admin: dict[str, str]) -> None:
    body = client.get(f"/api/v1/patients/{seeded['patient']}/force-proposal", headers=admin).json()
    assert body["target_force_n"] == 10.0 and body["preset"]["name"] == "normal"
    assert "BMI 20.3" in body["reason"]
    heavy = client.post("/api/v1/patients", json={**PATIENT, "mrn": "H-1", "weight_kg": 90.0}, headers=admin).json()
    none = client.get(f"/api/v1/patients/{heavy['id']}/force-proposal", headers=admin).json()
    assert none["preset"] is None and "no preset covers BMI 35.2" in none["reason"]
