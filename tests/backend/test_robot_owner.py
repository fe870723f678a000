"""One robot, one owner: a scan's start and a teach session's start fired at the same moment on one robot never
both succeed (on SQLite and PostgreSQL). Each checks that the other has no row; without a turn per robot both
checks ran before either row was committed, and both starts went through (SQLite 15 of 20, PostgreSQL 17 of 25)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from fastapi.testclient import TestClient
from sqlalchemy import update

from backend.api.state import AppState
from backend.db.tables import DemonstrationSession, Role, Scan, ScanState, SessionState, User
from backend.errors import RobotBusy
from backend.schemas.demonstrations import SessionCreate
from backend.services import demonstrations, scans
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan

ROUNDS = 12


def _race(state: AppState, *starts: Callable[[Any, User], object], user_id: int) -> list[str]:
    """Run ``starts`` at once, each in its own thread and session; what each ended with."""
    barrier = threading.Barrier(len(starts))
    outcomes: list[str] = [""] * len(starts)

    def run(index: int, start: Callable[[Any, User], object]) -> None:
        with state.sessions() as db:
            user = db.get(User, user_id)
            assert user is not None
            barrier.wait()
            try:
                start(db, user)
                outcomes[index] = "started"
            except RobotBusy:
                outcomes[index] = "busy"

    threads = [threading.Thread(target=run, args=(i, s)) for i, s in enumerate(starts)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    return outcomes


def test_a_scan_start_and_a_teach_start_together_give_the_robot_one_owner(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician]
    robot_id = seeded["robot"]
    for _ in range(ROUNDS):
        scan_id = create_scan(client, seeded, clinician.headers)
        teach = SessionCreate(robot_id=robot_id, subject_kind="phantom", phantom_name="parametric-back")
        outcomes = _race(
            state,
            lambda db, user, scan_id=scan_id: scans.begin(db, scan_id, user, ceiling_n=30.0),
            lambda db, user, teach=teach: demonstrations.start_session(db, teach, user),
            user_id=clinician.user_id,
        )
        assert sorted(outcomes) == ["busy", "started"], outcomes
        with state.sessions() as db:  # hand the robot back for the next round (no worker ever ran)
            db.execute(update(Scan).where(Scan.id == scan_id).values(state=ScanState.aborted))
            db.execute(
                update(DemonstrationSession)
                .where(DemonstrationSession.robot_id == robot_id)
                .values(state=SessionState.stopped)
            )
            db.commit()


def test_two_starts_of_one_scan_start_it_once(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician]
    scan_id = create_scan(client, seeded, clinician.headers)
    outcomes: list[str] = []

    def begin(db: Any, user: User) -> None:
        try:
            scans.begin(db, scan_id, user, ceiling_n=30.0)
            outcomes.append("started")
        except Exception as error:  # the second sees the scan running: not a queued scan any more
            outcomes.append(type(error).__name__)

    _race(state, begin, begin, user_id=clinician.user_id)
    assert sorted(outcomes) == ["InvalidTransition", "started"], outcomes
