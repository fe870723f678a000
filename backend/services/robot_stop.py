"""Bookkeeping after a robot stop (the stop itself already reached the worker): scan state, session, audit.

The record must never turn a stop that worked into an error: when the database cannot be written (locked, disk
full, every pooled connection busy), a stop that reached a worker is still answered as accepted, and its record
is kept and written later by the reconciliation (``Reconciler.deferred``). A stop that reached no worker while the
database is unavailable is answered 503: nothing is known to have stopped.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from backend.db.engine import DATABASE_UNAVAILABLE, session_scope
from backend.db.tables import User
from backend.errors import InvalidTransition, Unavailable
from backend.schemas.robots import RobotStopResult
from backend.security import TokenClaims
from backend.services import audit, demonstrations, robots, scans

if TYPE_CHECKING:
    from backend.api.state import AppState

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StopRecord:
    """What the record of a robot stop says it ended: the scan, the teach session (each None if none)."""

    scan_id: int | None
    session_id: int | None


def record(state: AppState, robot_id: int, claims: TokenClaims, reached_scan: int | None) -> RobotStopResult:
    try:
        with session_scope(state.sessions) as db:
            stopped = write(db, robot_id, claims, reached_scan)
    except DATABASE_UNAVAILABLE as e:
        state.reconciler.deferred.add(
            f"robot {robot_id} stop by user {claims.user_id}", lambda db: write(db, robot_id, claims, reached_scan)
        )
        if reached_scan is None:
            raise Unavailable(
                f"the database is unavailable ({type(e).__name__}) and no worker of this backend drives robot "
                f"{robot_id}, so the stop reached nothing that moves; the record of it will be written when the "
                "database answers"
            ) from e
        log.error("robot %s stop reached scan %s's worker; its record is deferred: %s", robot_id, reached_scan, e)
        return RobotStopResult(
            robot_id=robot_id,
            stopped_scan_id=reached_scan,
            stopped_session_id=None,
            message=f"scan {reached_scan} is stopping (controlled stop, then retract); the database is unavailable "
            "just now, so the record of the stop will be written when it answers",
        )
    parts = [
        f"scan {stopped.scan_id} is stopping (controlled stop, then retract); the robot then stays stopped until a "
        "person acknowledges the stop"
        if stopped.scan_id
        else None
    ]
    parts.append(f"teach session {stopped.session_id} stopped" if stopped.session_id else None)
    message = "; ".join(p for p in parts if p) or "robot was idle; nothing to stop"
    return RobotStopResult(
        robot_id=robot_id, stopped_scan_id=stopped.scan_id, stopped_session_id=stopped.session_id, message=message
    )


def write(db: Session, robot_id: int, claims: TokenClaims, reached_scan: int | None) -> StopRecord:
    robots.load(db, robot_id)  # 404 for an unknown robot (the stop was still attempted)
    by = db.get(User, claims.user_id)
    scan_id = reached_scan or robots.active_scan_id(db, robot_id)
    reason = f"robot stop by {by.username if by else f'user {claims.user_id}'}"
    if scan_id is not None:
        _mark_scan(db, scan_id, by, reason)
    session_id = robots.recording_session_id(db, robot_id)
    if session_id is not None:
        demonstrations.stop_session(db, session_id, by, reason=reason)
    audit.record(db, by, "stop", "robot", robot_id, {"scan_id": scan_id, "session_id": session_id})
    return StopRecord(scan_id, session_id)


def _mark_scan(db: Session, scan_id: int, by: User | None, reason: str) -> None:
    try:
        scans.request_stop(db, scan_id, by, abort=True, reason=reason)
    except InvalidTransition:
        # It ended meanwhile: on its own, or by this very stop when the worker's end was written before this record
        # (a record deferred while the database failed). Either way the scan's history says who pressed stop.
        scans.note_command(db, scan_id, f"abort: {reason} (recorded after the scan had ended)")
