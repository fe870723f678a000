"""A stop that reached the worker is answered with success while the database refuses to be written, and its
record — and the scan's final state — follow once the database answers again.

Two failures, on SQLite and PostgreSQL: every write refused (``OperationalError``, as a full disk or a lock gives)
with reads still working, and no connection at all (the pool's ``TimeoutError``, as when every connection is
taken). The worker is a real one (the hold job); its end cannot be written either, so it is kept and retried."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event, select
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from sqlalchemy.orm import Session, sessionmaker

from backend.api import app as app_module
from backend.api.state import AppState
from backend.db.tables import AuditEvent, Role, Scan, ScanState
from tests.backend.conftest import Actor, make_settings
from tests.backend.helpers import create_scan, scan_state, wait_for, wait_for_state


class DatabaseFault:
    """Switchable faults: ``writes`` refuses every INSERT/UPDATE/DELETE; ``connections`` refuses every session."""

    def __init__(self) -> None:
        self.writes = False
        self.connections = False

    def before_execute(self, _conn: Any, _cursor: Any, statement: str, *_: Any) -> None:
        if self.writes and statement.lstrip().split(None, 1)[0].upper() in ("INSERT", "UPDATE", "DELETE"):
            raise OperationalError(statement, {}, Exception("database or disk is full"))

    def sessions(self, real: sessionmaker[Session]) -> Any:
        fault = self

        class Factory:
            def __call__(self, **kwargs: Any) -> Session:
                if fault.connections:
                    raise PoolTimeout("QueuePool limit of size 20 overflow 20 reached, connection timed out")
                return real(**kwargs)

            def __getattr__(self, name: str) -> Any:
                return getattr(real, name)

        return Factory()


@pytest.fixture
def fault() -> DatabaseFault:
    return DatabaseFault()


@pytest.fixture
def state(
    database_url: str, tmp_path: Path, fault: DatabaseFault, monkeypatch: pytest.MonkeyPatch
) -> Iterator[AppState]:
    real_factory = app_module.make_session_factory
    monkeypatch.setattr(app_module, "make_session_factory", lambda engine: fault.sessions(real_factory(engine)))
    settings = make_settings(
        database_url, tmp_path, job_params={"ticks": 100_000, "retract_ticks": 20}, reconcile_period_s=0.3
    )
    app_state = app_module.build_state(settings)
    event.listen(app_state.engine, "before_cursor_execute", fault.before_execute)
    yield app_state
    app_state.engine.dispose()


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


def _running_scan(client: TestClient, seeded: dict[str, int], headers: dict[str, str]) -> int:
    scan_id = create_scan(client, seeded, headers)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
    wait_for(
        lambda: any(e["state"] == "hold" for e in scan_state(client, scan_id, headers)["events"]),
        what="the job to hold",
    )
    return scan_id


@pytest.mark.parametrize("failure", ["writes", "connections"])
def test_robot_stop_is_accepted_while_the_database_fails_and_recorded_after(
    client: TestClient,
    state: AppState,
    seeded: dict[str, int],
    clinician: dict[str, str],
    fault: DatabaseFault,
    failure: str,
) -> None:
    scan_id = _running_scan(client, seeded, clinician)
    worker = state.supervisor.worker(scan_id)
    assert worker is not None
    setattr(fault, failure, True)
    try:
        response = client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=clinician)
        assert response.status_code == 202, response.text
        body = response.json()
        assert body["stopped_scan_id"] == scan_id and "database is unavailable" in body["message"]
        assert worker.wait(60), "the worker stopped and exited although nothing could be written"
        assert len(state.reconciler.deferred) == 1
    finally:
        setattr(fault, failure, False)
    scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"), timeout_s=60)
    assert scan["state"] == "aborted", "a robot stop is an abort"
    # Which is written first once the database answers — the deferred stop record or the worker's end — is a race;
    # the reason names the robot stop either way, and the scan's history says who pressed it.
    assert scan["abort_reason"].startswith("robot stop"), scan["abort_reason"]
    assert any(e["message"].startswith("abort: robot stop by") for e in scan["events"]), "the late stop record"
    with state.sessions() as db:
        audited = db.scalars(select(AuditEvent).where(AuditEvent.action == "stop", AuditEvent.resource == "robot"))
        assert [a.resource_id for a in audited] == [str(seeded["robot"])]
    robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
    assert robot["stop_latched"]["scan_id"] == scan_id
    assert len(state.reconciler.deferred) == 0


def test_a_stop_that_reached_nothing_is_not_claimed(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str], fault: DatabaseFault
) -> None:
    fault.connections = True
    try:
        response = client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=clinician)
    finally:
        fault.connections = False
    assert response.status_code == 503
    assert "reached nothing that moves" in response.json()["detail"]


def test_scan_abort_with_writes_refused_answers_stopping_and_ends_aborted(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str], fault: DatabaseFault
) -> None:
    scan_id = _running_scan(client, seeded, clinician)
    worker = state.supervisor.worker(scan_id)
    assert worker is not None
    fault.writes = True
    try:
        response = client.post(f"/api/v1/scans/{scan_id}/abort", headers=clinician, json={"reason": "patient moved"})
        assert response.status_code == 200, response.text
        assert response.json()["state"] == "stopping"
        assert worker.wait(60)
        with state.sessions() as db:  # nothing could be written: the record still says running
            assert db.scalar(select(Scan.state).where(Scan.id == scan_id)) == ScanState.running
    finally:
        fault.writes = False
    scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"), timeout_s=60)
    assert scan["state"] == "aborted" and scan["abort_reason"] == "patient moved"
    assert {"telemetry.csv", "result.json"} <= {a["name"] for a in scan["artifacts"]}
    assert scan["report"] is not None and scan["report"]["stop_reason"] == "patient moved"


def test_a_stop_recorded_after_its_scan_ended_stays_in_the_scans_history(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    """The deferred record of a stop can come after the worker's end was written (which one the database takes
    first is a race): the scan keeps its final state and its history says who pressed stop."""
    import datetime as dt

    from backend.db.engine import session_scope
    from backend.security import TokenClaims
    from backend.services import robot_stop
    from tests.backend.exports_fixtures import finish_scan

    clinician = actors[Role.clinician]
    scan_id = create_scan(client, seeded, clinician.headers)
    finish_scan(state, scan_id, reason="robot stop requested (user 1)")  # the worker's end, written first
    claims = TokenClaims(clinician.user_id, Role.clinician, dt.datetime.now(dt.UTC) + dt.timedelta(minutes=5))
    with session_scope(state.sessions) as db:
        robot_stop.write(db, seeded["robot"], claims, scan_id)
    scan = client.get(f"/api/v1/scans/{scan_id}", headers=clinician.headers).json()
    assert scan["state"] == "aborted" and scan["abort_reason"] == "robot stop requested (user 1)"
    late = [e["message"] for e in scan["events"] if "recorded after the scan had ended" in e["message"]]
    assert late and late[0].startswith("abort: robot stop by "), scan["events"]
