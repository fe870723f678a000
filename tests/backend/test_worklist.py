"""The worklist: scans of a period with state, patient, robot, operator and review; filters combine; an unknown
filter or a malformed date is a 422 that says what is allowed (and is audited as refused)."""

from __future__ import annotations

import datetime as dt

from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import finish_scan
from tests.backend.helpers import create_scan


def _ids(response) -> list[int]:  # type: ignore[no-untyped-def]
    assert response.status_code == 200, response.text
    return [item["scan_id"] for item in response.json()["items"]]


def test_the_worklist_shows_each_scan_with_its_patient_robot_operator_and_review(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    queued = create_scan(client, seeded, clinician)
    to_sign = create_scan(client, seeded, clinician)
    finish_scan(state, to_sign)
    signed = create_scan(client, seeded, clinician)
    finish_scan(state, signed)
    assert client.post(f"/api/v1/scans/{signed}/review/sign", json={}, headers=clinician).status_code == 200

    response = client.get("/api/v1/worklist", headers=clinician)
    assert _ids(response) == [signed, to_sign, queued]  # newest first
    rows = {r["scan_id"]: r for r in response.json()["items"]}
    assert rows[queued]["state"] == "queued" and rows[queued]["review"]["status"] == "none"
    assert rows[to_sign]["review"]["status"] == "preliminary" and rows[to_sign]["review"]["reviewer"] is None
    review = rows[signed]["review"]
    assert review["status"] == "final" and review["version"] == 1 and review["reviewer_name"] == "Test clinician"
    assert rows[signed]["patient"]["mrn"] == "MRN-0001" and rows[signed]["robot"]["id"] == seeded["robot"]
    assert rows[signed]["operator"].startswith("clinician-")

    assert _ids(client.get("/api/v1/worklist", params={"review": "preliminary"}, headers=clinician)) == [to_sign]
    both = client.get("/api/v1/worklist", params=[("review", "final"), ("review", "none")], headers=clinician)
    assert _ids(both) == [signed, queued]
    assert _ids(client.get("/api/v1/worklist", params={"state": "queued"}, headers=clinician)) == [queued]
    reviewer = actors[Role.clinician].user_id
    assert _ids(client.get("/api/v1/worklist", params={"reviewer_id": reviewer}, headers=clinician)) == [signed]
    assert _ids(client.get("/api/v1/worklist", params={"q": "doe"}, headers=clinician)) == [signed, to_sign, queued]
    assert _ids(client.get("/api/v1/worklist", params={"q": "nobody"}, headers=clinician)) == []
    future = (dt.datetime.now(dt.UTC) + dt.timedelta(hours=1)).isoformat()
    assert _ids(client.get("/api/v1/worklist", params={"since": future}, headers=clinician)) == []
    today = dt.datetime.now(dt.UTC).replace(hour=0, minute=0, second=0, microsecond=0)
    window = {"since": today.isoformat(), "until": (today + dt.timedelta(days=1)).isoformat()}
    assert len(_ids(client.get("/api/v1/worklist", params=window, headers=clinician))) == 3


def test_unknown_filters_and_malformed_dates_are_refused_with_the_reason(
    client: TestClient, state: AppState, actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician].headers
    unknown = client.get("/api/v1/worklist", params={"stat": "done"}, headers=clinician)
    assert unknown.status_code == 422
    assert "unknown filter 'stat'" in unknown.json()["detail"] and "state" in unknown.json()["detail"]
    for value in ("2026-13-45", "yesterday", "12/01/2026"):
        response = client.get("/api/v1/worklist", params={"since": value}, headers=clinician)
        assert response.status_code == 422 and "since" in response.json()["detail"], response.text
        assert value in response.json()["detail"]
    backwards = client.get(
        "/api/v1/worklist", params={"since": "2026-05-02T00:00Z", "until": "2026-05-01T00:00Z"}, headers=clinician
    )
    assert backwards.status_code == 422 and "must end after it starts" in backwards.json()["detail"]
    bad_state = client.get("/api/v1/worklist", params={"review": "signed"}, headers=clinician)
    assert bad_state.status_code == 422 and "preliminary" in bad_state.json()["detail"]

    state.audit_sink.flush()
    trail = client.get(
        "/api/v1/audit", params={"outcome": "refused", "resource": "worklist"}, headers=actors[Role.admin].headers
    ).json()["items"]
    assert len(trail) == 6 and all(e["detail"]["status"] == 422 for e in trail), [e["detail"] for e in trail]
    assert any("unknown filter 'stat'" in e["detail"]["reason"] for e in trail)
