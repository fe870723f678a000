"""Every endpoint × every role: the expected allow/deny, written out by hand from the issue's rules.

Integration clients create/read patients and read reports, never start or stop a robot; technicians manage
robots, presets, demonstrations and gain models and see no patient records; clinicians run scans; admins do
everything and alone manage users and read the audit trail. The table must list every operation of the
OpenAPI document (a new endpoint without a row fails the test).
"""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role, User
from tests.backend.conftest import Actor, signed_in_headers

A, C, T, I = "admin", "clinician", "technician", "integration"
PUBLIC = "public"
EVERYONE = (A, C, T, I)

EXPECTED: dict[tuple[str, str], tuple[str, ...]] = {
    ("POST", "/api/v1/auth/token"): (PUBLIC,),
    ("POST", "/api/v1/auth/logout"): EVERYONE,
    ("POST", "/api/v1/auth/ws-ticket"): EVERYONE,
    ("POST", "/api/v1/auth/password"): EVERYONE,
    ("GET", "/api/v1/auth/me"): EVERYONE,
    ("GET", "/api/v1/setup"): (PUBLIC,),
    ("POST", "/api/v1/setup/admin"): (PUBLIC,),
    ("GET", "/api/v1/health"): (PUBLIC,),  # the bare liveness probe
    ("GET", "/api/v1/health/details"): EVERYONE,
    ("GET", "/api/v1/users"): (A,),
    ("POST", "/api/v1/users"): (A,),
    ("GET", "/api/v1/users/{user_id}"): (A,),
    ("PATCH", "/api/v1/users/{user_id}"): (A,),
    ("POST", "/api/v1/users/{user_id}/unlock"): (A,),
    ("POST", "/api/v1/users/{user_id}/revoke-sessions"): (A,),
    ("GET", "/api/v1/clients"): (A,),
    ("POST", "/api/v1/clients"): (A,),
    ("GET", "/api/v1/clients/{client_pk}"): (A,),
    ("PATCH", "/api/v1/clients/{client_pk}"): (A,),
    ("POST", "/api/v1/clients/{client_pk}/rotate-secret"): (A,),
    ("GET", "/api/v1/patients"): (A, C, I),
    ("POST", "/api/v1/patients"): (A, C, I),
    ("GET", "/api/v1/patients/{patient_id}"): (A, C, I),
    # Hospital systems keep demographics current (issue 17: "the integration role cannot update demographics").
    ("PATCH", "/api/v1/patients/{patient_id}"): (A, C, I),
    ("GET", "/api/v1/patients/{patient_id}/history"): (A, C, I),
    ("GET", "/api/v1/worklist"): (A, C, I),
    ("GET", "/api/v1/scans/{scan_id}/review"): (A, C, I),
    ("POST", "/api/v1/scans/{scan_id}/review/sign"): (C,),  # a clinician signs; admins run the console
    ("POST", "/api/v1/scans/{scan_id}/review/amend"): (C,),
    ("GET", "/api/v1/patients/{patient_id}/force-proposal"): (A, C),
    ("GET", "/api/v1/presets"): (A, C, T),
    ("POST", "/api/v1/presets"): (A, T),
    ("GET", "/api/v1/presets/{preset_id}"): (A, C, T),
    ("PATCH", "/api/v1/presets/{preset_id}"): (A, T),
    ("DELETE", "/api/v1/presets/{preset_id}"): (A, T),
    ("GET", "/api/v1/robots"): (A, C, T),
    ("POST", "/api/v1/robots"): (A, T),
    ("GET", "/api/v1/robots/{robot_id}"): (A, C, T),
    ("PATCH", "/api/v1/robots/{robot_id}"): (A, T),
    ("DELETE", "/api/v1/robots/{robot_id}"): (A, T),
    ("POST", "/api/v1/robots/{robot_id}/stop"): (A, C, T),
    ("POST", "/api/v1/robots/{robot_id}/acknowledge"): (A, C, T),
    ("GET", "/api/v1/robots/{robot_id}/calibrations"): (A, C, T),
    ("POST", "/api/v1/robots/{robot_id}/calibrations"): (A, T),
    ("POST", "/api/v1/robots/{robot_id}/depth-snapshots"): (A, C),
    ("GET", "/api/v1/robots/{robot_id}/depth-snapshots/{snapshot_id}.png"): (A, C),
    ("GET", "/api/v1/demonstrations/sessions"): (A, T),
    ("POST", "/api/v1/demonstrations/sessions"): (A, T),
    ("GET", "/api/v1/demonstrations/sessions/{session_id}"): (A, T),
    ("POST", "/api/v1/demonstrations/sessions/{session_id}/stop"): (A, T),
    ("GET", "/api/v1/demonstrations/sessions/{session_id}/demonstrations"): (A, T),
    ("POST", "/api/v1/demonstrations/sessions/{session_id}/demonstrations"): (A, T),
    ("POST", "/api/v1/demonstrations/sessions/{session_id}/simulate"): (A, T),
    ("GET", "/api/v1/demonstrations/{demonstration_id}"): (A, T),
    ("GET", "/api/v1/demonstrations/{demonstration_id}/file"): (A, T),
    ("GET", "/api/v1/gain-models"): (A, C, T),
    ("POST", "/api/v1/gain-models"): (A, T),
    ("GET", "/api/v1/gain-models/{model_id}"): (A, C, T),
    ("POST", "/api/v1/gain-models/{model_id}/approve"): (A, T),
    ("GET", "/api/v1/gain-models/{model_id}/gains"): (A, C, T),
    ("GET", "/api/v1/scans"): (A, C, I),
    ("POST", "/api/v1/scans"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}"): (A, C, I),
    ("POST", "/api/v1/scans/{scan_id}/start"): (A, C),
    ("POST", "/api/v1/scans/{scan_id}/stop"): (A, C),
    ("POST", "/api/v1/scans/{scan_id}/abort"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}/artifacts"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}/artifacts/{name}"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}/coronal.png"): (A, C, I),
    ("GET", "/api/v1/scans/{scan_id}/export/dicom"): (A, C, I),
    ("GET", "/api/v1/scans/{scan_id}/export/dicom-sr"): (A, C, I),
    ("POST", "/api/v1/scans/{scan_id}/export/archive"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}/exports"): (A, C, I),
    ("POST", "/api/v1/exports/{job_id}/retry"): (A, C),
    ("GET", "/api/v1/modality-worklist"): (A, C),
    ("POST", "/api/v1/modality-worklist/patient"): (A, C),
    ("GET", "/api/v1/scans/{scan_id}/export/pdf"): (A, C, I),
    ("GET", "/api/v1/fhir/DiagnosticReport/{scan_id}"): (A, C, I),
    ("GET", "/api/v1/fhir/Observation/{observation_id}"): (A, C, I),
    ("GET", "/api/v1/fhir/Patient/{patient_id}"): (A, C, I),
    ("GET", "/api/v1/fhir/metadata"): (PUBLIC,),  # the CapabilityStatement: public, as FHIR expects
    ("GET", "/api/v1/fhir/CodeSystem/sonospine-measurement"): (A, C, I),
    ("GET", "/api/v1/fhir/Patient"): (A, C, I),
    ("GET", "/api/v1/fhir/DiagnosticReport"): (A, C, I),
    ("GET", "/api/v1/fhir/Observation"): (A, C, I),
    ("GET", "/api/v1/audit"): (A,),
}

# Calls that end the caller's own session: each gets a session of its own, so the later rows still sign in.
OWN_SESSION_ENDED = {("POST", "/api/v1/auth/logout")}

# Ids that name nothing: an allowed role then gets 404/422, never a side effect.
_PARAMS = {"name": "telemetry.csv", "observation_id": "scan-999999-curve-1-spa"}


def _user(state: AppState, user_id: int) -> User:
    with state.sessions() as db:
        user = db.get(User, user_id)
        assert user is not None
        return user


def _url(path: str) -> str:
    for key, value in _PARAMS.items():
        path = path.replace("{" + key + "}", value)
    while "{" in path:
        start, end = path.index("{"), path.index("}")
        path = path[:start] + "999999" + path[end + 1 :]
    return path


def _operations(client: TestClient, headers: dict[str, str]) -> set[tuple[str, str]]:
    paths = client.get("/openapi.json", headers=headers).json()["paths"]
    return {(method.upper(), path) for path, ops in paths.items() for method in ops}


def test_the_table_covers_every_operation(client: TestClient, admin: dict[str, str]) -> None:
    operations = _operations(client, admin)
    assert operations - EXPECTED.keys() == set(), "new endpoints need a row in EXPECTED"
    assert EXPECTED.keys() - operations == set(), "EXPECTED lists endpoints that no longer exist"


def test_the_api_document_is_for_signed_in_users(client: TestClient, actors: dict[Role, Actor]) -> None:
    assert client.get("/openapi.json").status_code == 401
    for actor in actors.values():
        assert client.get("/openapi.json", headers=actor.headers).status_code == 200


def test_every_endpoint_for_every_role(client: TestClient, state: AppState, actors: dict[Role, Actor]) -> None:
    failures = []
    for (method, path), allowed in sorted(EXPECTED.items()):
        for who in (None, *Role):
            headers = actors[who].headers if who is not None else {}
            if who is not None and (method, path) in OWN_SESSION_ENDED:
                headers = signed_in_headers(state, _user(state, actors[who].user_id))
            response = client.request(method, _url(path), headers=headers, json={} if method != "GET" else None)
            status = response.status_code
            if status >= 500:
                failures.append(f"{method} {path} as {who}: {status} {response.text[:120]}")
            elif PUBLIC in allowed:
                if status in (401, 403):
                    failures.append(f"{method} {path} is public but {who} got {status}")
            elif who is None:
                if status != 401:
                    failures.append(f"{method} {path} without a token: expected 401, got {status}")
            elif who.value in allowed and status in (401, 403):
                failures.append(f"{method} {path} as {who.value}: allowed, got {status} {response.text[:80]}")
            elif who.value not in allowed and status != 403:
                failures.append(f"{method} {path} as {who.value}: must be 403, got {status}")
            elif status in (401, 403) and "role" not in response.json().get("detail", "") and who is not None:
                failures.append(f"{method} {path}: a denial must say which roles may ({response.text[:80]})")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("role", [Role.integration])
def test_integration_clients_never_start_or_stop_a_robot(
    client: TestClient, actors: dict[Role, Actor], seeded: dict[str, int], role: Role
) -> None:
    headers = actors[role].headers
    assert client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=headers).status_code == 403
    assert client.post(f"/api/v1/robots/{seeded['robot']}/acknowledge", headers=headers).status_code == 403
    clinician = actors[Role.clinician].headers
    scan = client.post(
        "/api/v1/scans",
        json={"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]},
        headers=clinician,
    ).json()
    for action in ("start", "stop", "abort"):
        assert client.post(f"/api/v1/scans/{scan['id']}/{action}", headers=headers).status_code == 403
    assert client.get(f"/api/v1/scans/{scan['id']}", headers=headers).status_code == 200  # it may read reports
