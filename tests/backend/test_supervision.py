"""Worker supervision: a worker that dies, hangs or fails aborts its scan with the reason, and whatever it
recorded up to then stays readable; a backend restart closes scans it left running."""

from __future__ import annotations

import itertools
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.api.app import build_state, create_app
from backend.api.state import AppState
from backend.db.tables import Role
from controller.worker.artifacts import FRAMES_FILE, PARTIAL_SUFFIX
from controller.worker.frames import read_frames
from tests.backend.conftest import Actor, make_settings
from tests.backend.helpers import add_running_scan, create_scan, scan_state, wait_for, wait_for_state, ws_ticket


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


@pytest.fixture
def worker_options() -> dict[str, Any]:
    # reconcile_period_s: the test backend's own passes stay out of the restart test (it plays the dead backend).
    return {"job_params": {"ticks": 100_000, "frame_every": 5}, "worker_timeout_s": 1.0, "reconcile_period_s": 300.0}


def _start(client: TestClient, seeded: dict[str, int], headers: dict[str, str]) -> int:
    scan_id = create_scan(client, seeded, headers)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
    return scan_id


def test_killed_worker_aborts_the_scan_and_keeps_its_frames(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = _start(client, seeded, clinician)
    partial = state.store.scan_dir(scan_id) / (FRAMES_FILE + PARTIAL_SUFFIX)
    wait_for(lambda: partial.exists() and len(list(read_frames(partial))) >= 10, what="frames on disk")
    worker = state.supervisor.worker(scan_id)
    assert worker is not None and worker.pid is not None
    # the scan job's frames directory as a killed worker leaves it: a header its writer never closed
    frames_dir = state.store.scan_dir(scan_id) / "frames"
    frames_dir.mkdir()
    (frames_dir / "frames.json").write_text(json.dumps({"schema": "sonospine.frames/1", "complete": False}))
    os.kill(worker.pid, signal.SIGKILL)  # mid-scan, maybe mid-write

    scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
    assert scan["state"] == "aborted"
    assert "killed by SIGKILL" in scan["abort_reason"]
    frames = {a["name"]: a for a in scan["artifacts"]}[FRAMES_FILE]
    assert frames["complete"] is False
    frames_dir_row = {a["name"]: a for a in scan["artifacts"]}["frames"]
    assert frames_dir_row["complete"] is False, "listed, and marked as recorded up to the kill"
    header = client.get(f"/api/v1/scans/{scan_id}/artifacts/frames", headers=clinician)
    assert header.status_code == 200 and header.json()["schema"] == "sonospine.frames/1"
    data = client.get(f"/api/v1/scans/{scan_id}/artifacts/{FRAMES_FILE}", headers=clinician)
    assert data.status_code == 200
    copy = Path(state.settings.data_dir) / "frames-copy.ssf"
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_bytes(data.content)
    recovered = list(read_frames(copy))
    assert len(recovered) >= 10
    ticks = [int(f.image[0, 0]) for f in recovered]
    assert ticks == sorted(ticks) and all(b - a == 5 for a, b in itertools.pairwise(ticks))
    telemetry = client.get(f"/api/v1/scans/{scan_id}/artifacts/telemetry.csv", headers=clinician)
    assert telemetry.status_code == 200 and telemetry.text.startswith("time_s,state,force_n")
    robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
    assert robot["activity"] == "stopped"  # latched: no automatic restart after a stop
    assert robot["stop_latched"]["scan_id"] == scan_id and "killed by SIGKILL" in robot["stop_latched"]["reason"]
    next_scan = create_scan(client, seeded, clinician)
    refused = client.post(f"/api/v1/scans/{next_scan}/start", headers=clinician)
    assert refused.status_code == 409 and refused.json()["code"] == "robot_stopped"
    acknowledged = client.post(f"/api/v1/robots/{seeded['robot']}/acknowledge", headers=clinician)
    assert acknowledged.status_code == 200 and acknowledged.json()["activity"] == "idle"
    assert client.post(f"/api/v1/scans/{next_scan}/start", headers=clinician).status_code == 200
    client.post(f"/api/v1/scans/{next_scan}/stop", headers=clinician)
    assert wait_for_state(client, next_scan, clinician, ("aborted", "done"))["state"] == "done"


@pytest.mark.sqlite_only
class TestFaultyJobs:
    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"job_params": {"ticks": 100_000, "hang_at_tick": 20}, "stall_timeout_s": 1.0}

    def test_a_hung_worker_is_killed_and_the_scan_aborted(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = _start(client, seeded, clinician)
        scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
        # It still beats (its beat has a thread of its own), but its loop makes no tick: hung, not slow.
        assert scan["state"] == "aborted" and "worker made no progress for" in scan["abort_reason"]


@pytest.mark.sqlite_only
class TestCrawlingJob:
    """Ticks that each take longer than the worker timeout (0.5 s here): a loop that crawls, as a simulated scan
    does while it waits for its renderer on a busy machine. It lives (its beat has a thread of its own) and it
    progresses, so it is slow, not dead: it ends done."""

    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"job_params": {"ticks": 6, "tick_wait_s": 0.8, "retract_ticks": 1}, "worker_timeout_s": 0.5}

    def test_a_crawling_worker_is_not_killed(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = _start(client, seeded, clinician)
        scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"), timeout_s=120)
        assert scan["state"] == "done", scan["abort_reason"]
        assert scan["report"]["ticks"] == 7


@pytest.mark.sqlite_only
class TestFailingJob:
    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"job_params": {"ticks": 100_000, "fail_at_tick": 15}}

    def test_a_job_error_aborts_the_scan_with_the_error(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = _start(client, seeded, clinician)
        scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
        assert scan["state"] == "aborted"
        assert "injected failure at tick 15" in scan["abort_reason"]
        assert any(e["kind"] == "error" for e in scan["events"])


@pytest.mark.sqlite_only
class TestJobThatStopsItself:
    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"job_params": {"ticks": 100_000, "self_stop_at_tick": 15}}

    def test_a_job_that_stops_itself_aborts_the_scan_with_its_reason(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        """A safety stop inside the job ends with a clean exit and a report; the scan is still not 'done'."""
        scan_id = _start(client, seeded, clinician)
        scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
        assert scan["state"] == "aborted", scan["abort_reason"]
        assert scan["abort_reason"] == "safety: injected stop at tick 15"
        assert scan["report"]["state"] == "aborted"  # the job's own report is kept
        robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
        assert robot["activity"] == "stopped" and robot["stop_latched"]["scan_id"] == scan_id
        assert robot["stop_latched"]["reason"] == "safety: injected stop at tick 15"


@pytest.mark.sqlite_only
class TestBadJobName:
    @pytest.fixture
    def worker_options(self) -> dict[str, Any]:
        return {"scan_job": "no-such-job"}

    def test_an_unknown_job_is_reported_not_hidden(
        self, client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
    ) -> None:
        scan_id = _start(client, seeded, clinician)
        scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
        assert scan["state"] == "aborted" and "'no-such-job' is not known" in scan["abort_reason"]
        # Its control loop never ran, so it never commanded the robot: nothing to check on it, nothing latched.
        robot = client.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
        assert robot["activity"] == "idle" and robot["stop_latched"] is None


@pytest.mark.sqlite_only
def test_telemetry_streams_over_the_websocket(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician]
    scan_id = _start(client, seeded, clinician.headers)
    ticket = ws_ticket(client, clinician.headers)
    with client.websocket_connect(f"/api/v1/scans/{scan_id}/telemetry?ticket={ticket}") as ws:
        samples = []
        while len(samples) < 20:
            message = ws.receive_json()
            if message["type"] == "telemetry":
                samples.append(message)
        assert all(m["scan_id"] == scan_id for m in samples)
        first = samples[0]
        assert first["target_force_n"] == 10.0 and len(first["p_world_probe_m"]) == 3
        assert len(first["q_world_probe_wxyz"]) == 4
        assert [m["seq"] for m in samples] == sorted(m["seq"] for m in samples)
        client.post(f"/api/v1/scans/{scan_id}/stop", headers=clinician.headers)
        while (message := ws.receive_json())["type"] != "end":
            pass
        assert message["state"] == "done"


@pytest.mark.sqlite_only
def test_telemetry_needs_a_clinician_token(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    from starlette.websockets import WebSocketDisconnect

    token = actors[Role.clinician].headers["Authorization"].removeprefix("Bearer ")
    for query, code in (("", 4401), ("ticket=garbage", 4401), (f"token={token}", 4401)):  # never a token in a URL
        with (
            pytest.raises(WebSocketDisconnect) as info,
            client.websocket_connect(f"/api/v1/scans/{scan_id}/telemetry?{query}") as ws,
        ):
            ws.receive_json()
        assert info.value.code == code
    integration = ws_ticket(client, actors[Role.integration].headers)
    with (
        pytest.raises(WebSocketDisconnect) as info,
        client.websocket_connect(f"/api/v1/scans/{scan_id}/telemetry?ticket={integration}") as ws,
    ):
        ws.receive_json()
    assert info.value.code == 4403


def test_restart_closes_scans_left_running(
    database_url: str, tmp_path: Path, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    with state.sessions() as db:
        orphan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)
    fresh = build_state(make_settings(database_url, tmp_path))
    with TestClient(create_app(state=fresh)) as restarted:
        scan = scan_state(restarted, orphan_id, actors[Role.clinician].headers)
        robot = restarted.get(f"/api/v1/robots/{seeded['robot']}", headers=actors[Role.clinician].headers).json()
    fresh.engine.dispose()
    assert scan["state"] == "aborted"
    assert scan["abort_reason"].startswith("backend restarted; worker ended: ")  # no result.json: says so
    assert robot["activity"] == "stopped" and robot["stop_latched"]["scan_id"] == orphan_id
    assert "backend restarted" in robot["stop_latched"]["reason"]


@pytest.mark.sqlite_only
def test_robot_stop_reaches_the_worker_while_the_database_is_locked(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    """The stop goes to the worker before any database access: with every write blocked, the worker still
    stops and retracts; the bookkeeping follows once the database is free."""
    import sqlite3
    import threading

    scan_id = _start(client, seeded, clinician)
    wait_for(lambda: state.supervisor.worker(scan_id) is not None, what="the worker")
    worker = state.supervisor.worker(scan_id)
    assert worker is not None and worker.pid is not None
    wait_for(
        lambda: any(e["state"] == "hold" for e in scan_state(client, scan_id, clinician)["events"]),
        what="the job to hold",
    )
    database = state.settings.resolved_database_url.removeprefix("sqlite:///")
    blocker = sqlite3.connect(database, isolation_level=None, timeout=1)
    blocker.execute("BEGIN IMMEDIATE")  # holds the write lock: no commit can happen until it is released
    responses: list[int] = []
    caller = threading.Thread(
        target=lambda: responses.append(
            client.post(f"/api/v1/robots/{seeded['robot']}/stop", headers=clinician).status_code
        )
    )
    try:
        caller.start()
        wait_for(lambda: _exited(worker.pid), timeout_s=20, what="the worker to stop with the database locked")
        assert not responses  # the request is still waiting to write its record
    finally:
        blocker.execute("ROLLBACK")
        blocker.close()
    caller.join(60)
    assert responses == [202]
    scan = wait_for_state(client, scan_id, clinician, ("aborted", "done"))
    assert scan["state"] == "aborted" and "robot stop" in scan["abort_reason"]


def _exited(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped) counts as exited
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"
