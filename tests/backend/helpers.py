"""Small helpers for the backend tests."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.tables import ForceSource, Scan, ScanState

T = TypeVar("T")


def wait_for(condition: Callable[[], T], timeout_s: float = 30.0, what: str = "condition") -> T:
    """Poll until ``condition()`` is truthy. The bound is generous: the test asserts outcomes, not speed."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


def scan_state(client: TestClient, scan_id: int, headers: dict[str, str]) -> dict[str, Any]:
    response = client.get(f"/api/v1/scans/{scan_id}", headers=headers)
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def wait_for_state(
    client: TestClient, scan_id: int, headers: dict[str, str], states: tuple[str, ...], timeout_s: float = 30.0
) -> dict[str, Any]:
    def reached() -> dict[str, Any] | None:
        scan = scan_state(client, scan_id, headers)
        return scan if scan["state"] in states else None

    scan = wait_for(reached, timeout_s, f"scan {scan_id} to reach {states}")
    assert scan is not None  # wait_for returns only a truthy value
    return scan


def create_scan(client: TestClient, seeded: dict[str, int], headers: dict[str, str], **extra: Any) -> int:
    body = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"], **extra}
    response = client.post("/api/v1/scans", json=body, headers=headers)
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def add_running_scan(db: Session, seeded: dict[str, int], created_by_id: int) -> int:
    """A hold-job scan recorded as running (as if its worker had started), committed; returns its id."""
    scan = Scan(
        patient_id=seeded["patient"],
        robot_id=seeded["robot"],
        target_force_n=10.0,
        force_source=ForceSource.explicit,
        job="hold",
        state=ScanState.running,
        created_by_id=created_by_id,
        started_at=utcnow(),
    )
    db.add(scan)
    db.commit()
    return scan.id


def ws_ticket(client: TestClient, headers: dict[str, str]) -> str:
    """A single-use WebSocket ticket for the signed-in user of ``headers`` (tokens never go into URLs)."""
    response = client.post("/api/v1/auth/ws-ticket", headers=headers)
    assert response.status_code == 200, response.text
    return str(response.json()["ticket"])
