"""The latched robot stop: after a started scan ends aborted, the robot stays stopped until a person acknowledges it.

``latch`` runs inside the transaction that ends the scan, so the scan is never recorded aborted with its robot
free. ``ensure_clear`` is the guard of every start (scan, teach session): it reads the robot row locked
(``FOR UPDATE`` on PostgreSQL; SQLite has one writer at a time), after the caller's own write, so a scan ending
aborted at the same moment is either seen or blocks the start until it is. ``acknowledge`` is the only way out.
"""

from __future__ import annotations

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.tables import Robot, Scan, ScanEvent, ScanEventKind, User
from backend.errors import Conflict, NotFound, RobotStopped
from backend.schemas.robots import RobotAcknowledge, RobotPublic, StopLatch
from backend.services import audit, robots

RELEASE_HINT = (
    "It stays stopped until a person acknowledges the stop: check the robot and the patient, then press "
    "'Acknowledge stop' on the Robots page (POST /api/v1/robots/{robot_id}/acknowledge)."
)


def describe(robot_id: int, name: str, latch: StopLatch) -> str:
    """What a person reads when something is refused: which robot, why and when it stopped, how to release it."""
    scan = f", scan {latch.scan_id}" if latch.scan_id is not None else ""
    return (
        f"robot {name!r} is stopped since {latch.at:%Y-%m-%d %H:%M:%S} UTC{scan}: {latch.reason}. "
        + RELEASE_HINT.format(robot_id=robot_id)
    )


def latch(db: Session, robot_id: int, scan_id: int, reason: str) -> None:
    """Latch the robot's stop in the caller's transaction; an earlier unacknowledged stop is kept as it is."""
    db.execute(
        update(Robot)
        .where(Robot.id == robot_id, Robot.stop_latched_at.is_(None))
        .values(stop_latched_at=utcnow(), stop_reason=reason, stop_scan_id=scan_id)
    )


def ensure_clear(db: Session, robot_id: int) -> None:
    """Raise ``RobotStopped`` if the robot's stop is latched (the caller rolls back its transaction)."""
    row = db.execute(
        select(Robot.name, Robot.stop_latched_at, Robot.stop_reason, Robot.stop_scan_id)
        .where(Robot.id == robot_id)
        .with_for_update()
    ).one_or_none()
    if row is None:
        raise NotFound("robot", robot_id)
    if row.stop_latched_at is not None:
        latched = StopLatch(reason=row.stop_reason or "stopped", at=row.stop_latched_at, scan_id=row.stop_scan_id)
        raise RobotStopped(describe(robot_id, row.name, latched))


def acknowledge(db: Session, robot_id: int, body: RobotAcknowledge, by: User) -> RobotPublic:
    """Clear the latch (a person has checked the robot and the patient). Nothing starts moving."""
    robot = db.get(Robot, robot_id, with_for_update=True, populate_existing=True)
    if robot is None:
        raise NotFound("robot", robot_id)
    latched = robots.stop_latch_of(robot)
    if latched is None:
        db.rollback()
        raise Conflict(f"robot {robot.name!r} is not stopped; there is no stop to acknowledge")
    robot.stop_latched_at, robot.stop_reason, robot.stop_scan_id = None, None, None
    detail = {"reason": latched.reason, "stopped_at": latched.at.isoformat(), "scan_id": latched.scan_id}
    if body.note:
        detail["note"] = body.note
    audit.record(db, by, "acknowledge_stop", "robot", robot.id, detail)
    if latched.scan_id is not None and db.get(Scan, latched.scan_id) is not None:
        message = f"robot stop acknowledged by {by.username}" + (f": {body.note}" if body.note else "")
        db.add(ScanEvent(scan_id=latched.scan_id, kind=ScanEventKind.command, message=message, data={}))
    db.commit()
    return robots.public(db, robot)
