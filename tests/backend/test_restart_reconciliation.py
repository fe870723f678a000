"""Restart reconciliation: a backend that died mid-scan leaves its worker running; the restarted backend waits for
that worker to end (or stops it), registers every file it left, keeps the report its result.json holds, ends the
scan with the worker's own stop reason, and only then frees the robot. Periodic passes do the same for a scan
whose worker is gone, and leave alone a scan whose start is under way."""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.api.app import build_state, create_app
from backend.api.state import AppState
from backend.db.tables import Role
from backend.services.worker_process import WorkerProcess
from controller.scan.report import Durations, ForceSummary, ScanReport, SweepSummary, TrackingSummary
from controller.worker.artifacts import RESULT_JSON
from controller.worker.lease import lease_holder
from tests.backend.conftest import Actor, make_settings
from tests.backend.helpers import add_running_scan, create_scan, scan_state, wait_for, wait_for_state

RETRACT_TICKS = 600  # 6 s of retract at the hold job's 10 ms: still retracting when the new backend starts


@pytest.fixture
def worker_options() -> dict[str, Any]:
    # The first backend's own passes are held off (it plays the backend that dies); the tests run them by hand.
    return {
        "job_params": {"ticks": 100_000, "frame_every": 5, "retract_ticks": RETRACT_TICKS},
        "reconcile_period_s": 300.0,
    }


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


@contextmanager
def _restarted(database_url: str, tmp_path: Path, **worker: Any) -> Iterator[tuple[AppState, TestClient]]:
    """A second backend on the same database and artifact folder, as after a restart."""
    fresh = build_state(make_settings(database_url, tmp_path, **{"reconcile_period_s": 0.5, **worker}))
    try:
        with TestClient(create_app(state=fresh)) as client:
            yield fresh, client
    finally:
        fresh.engine.dispose()


def _abandon(worker: WorkerProcess) -> None:
    """What the death of its backend (``kill -9``) looks like to a worker: its pulse's liveness pipe closes (the
    kernel closes it for a dead process), and nothing of what the worker sends afterwards is ever recorded."""
    worker._on_event = lambda *_: None  # type: ignore[method-assign]
    worker._on_exit = lambda *_: None  # type: ignore[method-assign]
    worker._end_pulse()


def _start_and_abandon(client: TestClient, state: AppState, seeded: dict[str, int], headers: dict[str, str]) -> int:
    scan_id = create_scan(client, seeded, headers)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=headers).status_code == 200
    wait_for(
        lambda: any(e["state"] == "hold" for e in scan_state(client, scan_id, headers)["events"]),
        what="the job to hold",
    )
    wait_for(lambda: (state.store.scan_dir(scan_id) / "frames.ssf.partial").exists(), what="frames on disk")
    worker = state.supervisor.worker(scan_id)
    assert worker is not None
    _abandon(worker)
    return scan_id


def test_restart_waits_for_the_leftover_worker_then_keeps_its_files_report_and_reason(
    database_url: str, tmp_path: Path, client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict
) -> None:
    scan_id = _start_and_abandon(client, state, seeded, clinician)
    lease = state.supervisor.lease_path(seeded["robot"])
    with _restarted(database_url, tmp_path) as (fresh, restarted):
        # The old worker is still retracting: the robot is not released to anyone yet.
        early = scan_state(restarted, scan_id, clinician)
        assert lease_holder(lease) is not None, "the test needs the old worker still retracting here"
        assert early["state"] in ("running", "stopping"), "released while the old worker still drove the robot"
        other = create_scan(restarted, seeded, clinician)
        refused = restarted.post(f"/api/v1/scans/{other}/start", headers=clinician)
        assert refused.status_code == 409, refused.text
        scan = wait_for_state(restarted, scan_id, clinician, ("aborted", "done"), timeout_s=60)
        assert lease_holder(lease) is None, "ended only once the worker let go of the robot"
        assert scan["state"] == "aborted"
        assert scan["abort_reason"].startswith("backend restarted; worker ended: ")
        assert "the backend closed the link" in scan["abort_reason"], "the worker's own stop reason"
        names = {a["name"]: a for a in scan["artifacts"]}
        for name in (RESULT_JSON, "telemetry.csv", "frames.ssf", "worker.log"):
            assert name in names, f"{name} not registered: {sorted(names)}"
        assert names["frames.ssf"]["complete"] is True  # the worker finished its files itself
        report = scan["report"]
        assert report is not None and report["stopped"] is True
        assert report["stop_reason"] in scan["abort_reason"]
        on_disk = json.loads((state.store.scan_dir(scan_id) / RESULT_JSON).read_text())
        assert report == on_disk
        frames = restarted.get(f"/api/v1/scans/{scan_id}/artifacts/frames.ssf", headers=clinician)
        assert frames.status_code == 200 and len(frames.content) == names["frames.ssf"]["size_bytes"]
        robot = restarted.get(f"/api/v1/robots/{seeded['robot']}", headers=clinician).json()
        assert robot["stop_latched"]["scan_id"] == scan_id, "latched: a person checks the robot first"
        assert fresh.supervisor.active_scan_ids() == []


@pytest.mark.sqlite_only  # process handling, the same on either database
def test_a_leftover_worker_that_holds_on_is_stopped_before_the_robot_is_released(
    database_url: str, tmp_path: Path, client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician).status_code == 200
    worker = wait_for(lambda: state.supervisor.worker(scan_id), what="the worker")
    wait_for(lambda: lease_holder(state.supervisor.lease_path(seeded["robot"])), what="the worker's lease")
    telemetry = state.store.scan_dir(scan_id) / "telemetry.csv.partial"
    wait_for(lambda: telemetry.exists() and telemetry.stat().st_size > 0, what="telemetry on disk")
    pid = worker.pid
    assert pid is not None
    # A worker stuck in its loop (it cannot retract) outlives its backend for good.
    os.kill(pid, signal.SIGSTOP)  #: frozen, lease held; the old backend is abandoned before it notices
    _abandon(worker)
    try:
        with _restarted(database_url, tmp_path, leftover_wait_s=1.0, reconcile_period_s=0.2) as (_fresh, restarted):
            scan = wait_for_state(restarted, scan_id, clinician, ("aborted", "done"), timeout_s=60)
            assert scan["state"] == "aborted"
            assert f"killed by the backend (pid {pid})" in scan["abort_reason"]
            assert lease_holder(state.supervisor.lease_path(seeded["robot"])) is None
            names = {a["name"]: a for a in scan["artifacts"]}
            assert names["telemetry.csv"]["complete"] is False, "recorded up to the kill, listed as incomplete"
    finally:
        with suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _valid_report(stop_reason: str) -> dict[str, Any]:
    report = ScanReport(
        state="aborted",
        stop_reason=stop_reason,
        force=ForceSummary(target_n=10.0, rms_error_n=0.4),
        tracking=TrackingSummary(detection_rate=0.8),
        frames=120,
        durations=Durations(sweep_s=12.0, total_s=20.0),
        sweep=SweepSummary(start_y_mm=0.0, end_y_mm=300.0, speed_mm_s=5.0),
        max_cobb_estimate_deg=21.5,
    )
    return report.to_json()


def test_restart_stores_a_typed_report_left_by_a_dead_backends_worker(
    database_url: str, tmp_path: Path, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    """As a worker leaves its folder when its backend died long before the restart (the worker is gone)."""
    headers = actors[Role.clinician].headers
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)
    folder = state.store.scan_dir(scan_id)
    (folder / "frames").mkdir(parents=True)
    (folder / "frames" / "frames.json").write_text(json.dumps({"schema": "sonospine.frames/1", "complete": True}))
    (folder / "telemetry.csv.partial").write_text("time_s,state,force_n\n0.0,sweep,9.8\n")
    (folder / "worker.log").write_text("worker log\n")
    reason = "backend silent for 205 ms (limit 200 ms)"
    (folder / RESULT_JSON).write_text(json.dumps(_valid_report(reason)))
    with _restarted(database_url, tmp_path) as (_fresh, restarted):
        scan = scan_state(restarted, scan_id, headers)  # the worker is long gone: ended at start-up
        assert scan["state"] == "aborted"
        assert scan["abort_reason"] == f"backend restarted; worker ended: {reason}"
        assert scan["report"]["schema"] == "sonospine.report/1" and scan["report"]["stop_reason"] == reason
        assert scan["max_cobb_estimate_deg"] == pytest.approx(21.5)
        names = {a["name"]: a for a in scan["artifacts"]}
        assert names["frames"]["complete"] is True and names["telemetry.csv"]["complete"] is False
        assert {RESULT_JSON, "worker.log"} <= set(names)


def test_an_invalid_report_is_not_stored_and_the_reason_says_so(
    database_url: str, tmp_path: Path, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)
    broken = {**_valid_report("x"), "frames": "many"}
    broken.pop("stop_reason")
    state.store.scan_dir(scan_id).mkdir(parents=True)
    (state.store.scan_dir(scan_id) / RESULT_JSON).write_text(json.dumps(broken))
    with _restarted(database_url, tmp_path) as (_fresh, restarted):
        scan = scan_state(restarted, scan_id, actors[Role.clinician].headers)
        assert scan["state"] == "aborted" and scan["report"] is None
        assert "is not a valid sonospine.report/1 report" in scan["abort_reason"]
        assert RESULT_JSON in {a["name"] for a in scan["artifacts"]}, "still listed, to be read by a person"


def test_periodic_pass_ends_a_scan_whose_worker_is_gone(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)  # after this backend started
    assert [e.scan_id for e in state.reconciler.run_once().ended] == [scan_id]
    scan = scan_state(client, scan_id, headers)
    assert scan["state"] == "aborted"
    assert scan["abort_reason"].startswith("its worker is gone; worker ended: ")
    assert state.reconciler.run_once().ended == [], "once only"


def test_a_pass_leaves_a_scan_whose_start_is_under_way(
    state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    """Between the start's commit (running) and its worker's launch the scan has no worker yet: not an orphan."""
    with state.sessions() as db:
        scan_id = add_running_scan(db, seeded, actors[Role.clinician].user_id)
    with state.supervisor.starting(scan_id):
        assert state.reconciler.run_once().ended == []
    assert [e.scan_id for e in state.reconciler.run_once().ended] == [scan_id]


def test_an_abort_after_the_restart_does_not_release_the_robot_while_the_old_worker_drives_it(
    database_url: str, tmp_path: Path, client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict
) -> None:
    scan_id = _start_and_abandon(client, state, seeded, clinician)
    lease = state.supervisor.lease_path(seeded["robot"])
    with _restarted(database_url, tmp_path) as (_fresh, restarted):
        assert lease_holder(lease) is not None, "the test needs the old worker still retracting here"
        response = restarted.post(f"/api/v1/scans/{scan_id}/abort", headers=clinician, json={"reason": "operator"})
        assert response.status_code == 200, response.text
        assert response.json()["state"] == "stopping", "not ended while the old worker still holds the robot"
        scan = wait_for_state(restarted, scan_id, clinician, ("aborted", "done"), timeout_s=60)
        assert lease_holder(lease) is None
        assert scan["state"] == "aborted" and scan["abort_reason"] == "operator"
        assert scan["report"] is not None and "the backend closed the link" in scan["report"]["stop_reason"]
        assert RESULT_JSON in {a["name"] for a in scan["artifacts"]}
