"""Scans through the API: validation before anything moves, and whole runs with real worker processes.

The worker runs ``HoldJob`` (``controller.worker.testing``), a documented test job: the supervision, the link
and the recording are the real ones.
"""

from __future__ import annotations

import csv
import io
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.db.tables import Role
from tests.backend.conftest import PATIENT, Actor
from tests.backend.helpers import create_scan, scan_state, wait_for, wait_for_state


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


# Validation --------------------------------------------------------------------------------------------------------


def test_scan_uses_the_preset_force(client: TestClient, seeded: dict[str, int], clinician: dict[str, str]) -> None:
    scan = scan_state(client, create_scan(client, seeded, clinician), clinician)
    assert scan["state"] == "queued" and scan["target_force_n"] == 10.0 and scan["force_source"] == "preset"


def test_explicit_force_wins_and_is_recorded(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan = scan_state(client, create_scan(client, seeded, clinician, target_force_n=8.5), clinician)
    assert scan["target_force_n"] == 8.5 and scan["force_source"] == "explicit"


@pytest.mark.parametrize(
    ("change", "status", "needle"),
    [
        ({"patient_id": 999_999}, 404, "patient 999999 does not exist"),
        ({"robot_id": 999_999}, 404, "robot 999999 does not exist"),
        ({"preset_id": 999_999}, 404, "force preset 999999 does not exist"),
        ({"preset_id": None}, 422, "give preset_id"),
        ({"target_force_n": 31.0}, 422, "target_force_n"),
        ({"gain_model_id": 999_999}, 404, "gain model 999999 does not exist"),
    ],
)
def test_invalid_scans_are_refused_before_anything_moves(
    client: TestClient,
    seeded: dict[str, int],
    clinician: dict[str, str],
    change: dict[str, Any],
    status: int,
    needle: str,
) -> None:
    body = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"], **change}
    response = client.post("/api/v1/scans", json=body, headers=clinician)
    assert response.status_code == status, response.text
    assert needle in response.json()["detail"]
    assert client.get("/api/v1/scans", headers=clinician).json()["total"] == 0


def test_a_preset_for_another_bmi_is_refused(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str], admin: dict[str, str]
) -> None:
    heavy = client.post("/api/v1/patients", json={**PATIENT, "mrn": "H-1", "weight_kg": 90.0}, headers=admin).json()
    body = {"patient_id": heavy["id"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]}
    response = client.post("/api/v1/scans", json=body, headers=clinician)
    assert response.status_code == 422
    assert "patient's BMI is 35.2" in response.json()["detail"]


# Runs ---------------------------------------------------------------------------------------------------------------


def test_a_scan_runs_to_done_with_report_events_and_artifacts(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    started = client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician)
    assert started.status_code == 200, started.text
    assert started.json()["state"] == "running"
    scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
    assert scan["state"] == "done", scan
    assert scan["report"]["test_job"] is True and scan["report"]["stopped"] is False
    job_states = [e["state"] for e in scan["events"] if e["kind"] == "state"]
    assert job_states[0] == "queued" and "hold" in job_states and "retract" in job_states and job_states[-1] == "done"
    artifacts = {a["name"]: a for a in scan["artifacts"]}
    assert {"telemetry.csv", "result.json", "worker.log"} <= set(artifacts)
    assert all(a["complete"] for a in artifacts.values())
    telemetry = client.get(f"/api/v1/scans/{scan_id}/artifacts/telemetry.csv", headers=clinician)
    rows = list(csv.DictReader(io.StringIO(telemetry.text)))
    assert len(rows) >= 40 and rows[0]["state"] == "hold" and float(rows[0]["target_force_n"]) == 10.0


def test_one_active_scan_per_robot(client: TestClient, seeded: dict[str, int], clinician: dict[str, str]) -> None:
    first, second = create_scan(client, seeded, clinician), create_scan(client, seeded, clinician)
    assert client.post(f"/api/v1/scans/{first}/start", headers=clinician).status_code == 200
    response = client.post(f"/api/v1/scans/{second}/start", headers=clinician)
    assert response.status_code == 409
    assert response.json()["code"] == "robot_busy" and f"running scan {first}" in response.json()["detail"]
    assert scan_state(client, second, clinician)["state"] == "queued"
    client.post(f"/api/v1/scans/{first}/abort", headers=clinician)
    wait_for_state(client, first, clinician, ("aborted",))
    assert client.post(f"/api/v1/robots/{seeded['robot']}/acknowledge", headers=clinician).status_code == 200
    assert client.post(f"/api/v1/scans/{second}/start", headers=clinician).status_code == 200
    wait_for_state(client, second, clinician, ("done", "aborted"))


@pytest.mark.sqlite_only
def test_starting_twice_or_after_the_end_is_refused(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician)
    wait_for_state(client, scan_id, clinician, ("done",))
    response = client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician)
    assert response.status_code == 409 and "only a queued scan can be started" in response.json()["detail"]
    assert client.post(f"/api/v1/scans/{scan_id}/stop", headers=clinician).status_code == 409


def test_stopping_a_queued_scan_aborts_it(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    response = client.post(f"/api/v1/scans/{scan_id}/abort", json={"reason": "patient left"}, headers=clinician)
    assert response.json()["state"] == "aborted" and response.json()["abort_reason"] == "patient left"


class TestLongScans:
    """Scans that run until something stops them (the test job holds for 1000 s)."""

    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"job_params": {"ticks": 100_000, "frame_every": 5}, "worker_timeout_s": 1.0}

    def _running(self, client: TestClient, seeded: dict[str, int], headers: dict[str, str]) -> int:
        scan_id = create_scan(client, seeded, headers)
        assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
        wait_for(
            lambda: any(e["state"] == "hold" for e in scan_state(client, scan_id, headers)["events"]),
            what="the job to reach hold",
        )
        return scan_id

    @pytest.mark.sqlite_only
    def test_stop_is_a_controlled_stop_that_ends_done(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = self._running(client, seeded, clinician)
        response = client.post(f"/api/v1/scans/{scan_id}/stop", headers=clinician)
        assert response.status_code == 200 and response.json()["state"] in ("stopping", "done")
        scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
        assert scan["state"] == "done" and scan["report"]["stopped"] is True
        states = [e["state"] for e in scan["events"]]
        # The worker is told first (it is the one moving), so its retract may be recorded before the command.
        assert "stopping" in states and "retract" in states
        robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
        assert robot["activity"] == "idle" and robot["stop_latched"] is None  # a person's stop does not latch
        following = create_scan(client, seeded, clinician)
        assert client.post(f"/api/v1/scans/{following}/start", headers=clinician).status_code == 200
        client.post(f"/api/v1/scans/{following}/stop", headers=clinician)
        wait_for_state(client, following, clinician, ("done", "aborted"))

    @pytest.mark.sqlite_only
    def test_abort_retracts_and_ends_aborted_with_the_reason(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = self._running(client, seeded, clinician)
        client.post(f"/api/v1/scans/{scan_id}/abort", json={"reason": "patient moved"}, headers=clinician)
        scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
        assert scan["state"] == "aborted" and scan["abort_reason"] == "patient moved"
        assert scan["report"]["stop_reason"] == "patient moved"  # the job got the reason and retracted
        assert "retract" in [e["state"] for e in scan["events"]]

    def test_robot_stop_reaches_the_running_scan(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = self._running(client, seeded, clinician)
        response = client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=clinician)
        assert response.status_code == 202 and response.json()["stopped_scan_id"] == scan_id
        scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
        assert scan["state"] == "aborted" and "robot stop" in scan["abort_reason"]
        robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
        assert robot["activity"] == "stopped" and robot["stop_latched"]["scan_id"] == scan_id
        assert "robot stop" in robot["stop_latched"]["reason"]
