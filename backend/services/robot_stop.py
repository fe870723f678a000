"""Bookkeeping after a robot stop (the stop itself already reached the worker): scan state, session, audit."""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from backend.db.engine import session_scope
from backend.db.tables import User
from backend.errors import InvalidTransition
from backend.schemas.robots import RobotStopResult
from backend.security import TokenClaims
from backend.services import audit, demonstrations, robots, scans

if TYPE_CHECKING:
    from backend.api.state import AppState


def record(state: AppState, robot_id: int, claims: TokenClaims, reached_scan: int | None) -> RobotStopResult:
    with session_scope(state.sessions) as db:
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
    parts = [
        f"scan {scan_id} is stopping (controlled stop, then retract); the robot then stays stopped until a person "
        "acknowledges the stop"
        if scan_id
        else None
    ]
    parts.append(f"teach session {session_id} stopped" if session_id else None)
    message = "; ".join(p for p in parts if p) or "robot was idle; nothing to stop"
    return RobotStopResult(robot_id=robot_id, stopped_scan_id=scan_id, stopped_session_id=session_id, message=message)


def _mark_scan(db: Session, scan_id: int, by: User | None, reason: str) -> None:
    with contextlib.suppress(InvalidTransition):  # it ended on its own meanwhile
        scans.request_stop(db, scan_id, by, abort=True, reason=reason)
