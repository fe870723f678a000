"""Robots: the simulated arm or real xArms, with what each is doing now."""

from __future__ import annotations

from typing import Any, Literal

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.engine import serialize_writes
from backend.db.tables import (
    ACTIVE_SCAN_STATES,
    DemonstrationSession,
    Robot,
    RobotKind,
    Role,
    Scan,
    SessionState,
    User,
)
from backend.errors import Conflict, Forbidden, InUse, InvalidInput, NotFound, RobotBusy, RobotNotReady
from backend.schemas.calibrations import CalibrationSummary, CurrentCalibrations
from backend.schemas.common import Page
from backend.schemas.robots import (
    CALIBRATION_DOCUMENT_KEYS,
    Calibration,
    RobotCreate,
    RobotPublic,
    RobotUpdate,
    StopLatch,
)
from backend.schemas.slicer_stream import SlicerStreamSettings
from backend.services import audit

# Who may create, change and calibrate robots (the API's ``RobotEditor``; the command line checks the same).
ROBOT_EDITORS = (Role.admin, Role.technician)


def load_by_name(db: Session, name: str) -> Robot:
    robot = db.scalar(select(Robot).where(Robot.name == name))
    if robot is None:
        raise NotFound("robot", name)
    return robot


def editor(db: Session, username: str, doing: str = "change robots") -> User:
    """The account a change from the command line is made as: it must exist, be active and be allowed to edit
    robots, as through the API (the audit trail names a person, not a shell)."""
    user = db.scalar(select(User).where(User.username == username))
    if user is None:
        raise NotFound("user", username)
    allowed = ", ".join(r.value for r in ROBOT_EDITORS)
    if not user.is_active or user.role not in ROBOT_EDITORS:
        raise Forbidden(
            f"user {username!r} ({user.role.value}{'' if user.is_active else ', deactivated'}) may not {doing}; "
            f"allowed: an active account of role {allowed}"
        )
    return user


def load(db: Session, robot_id: int) -> Robot:
    robot = db.get(Robot, robot_id)
    if robot is None:
        raise NotFound("robot", robot_id)
    return robot


def check_ready(robot: Robot, what: Literal["scan", "teach"], job: str = "scan") -> None:
    """Refuse (409) a scan or teach session on a robot kind the control jobs do not drive end to end yet: it would
    run on the simulation instead, and a plausible result that never happened is the worst a record can hold.
    The test job ``hold`` drives no robot and is not checked."""
    from controller.worker.rig import SCAN_READY_KINDS, TEACH_READY_KINDS

    if what == "scan" and job == "hold":
        return
    ready = SCAN_READY_KINDS if what == "scan" else TEACH_READY_KINDS
    if robot.kind.value not in ready:
        doing = "scans" if what == "scan" else "teach sessions"
        raise RobotNotReady(
            f"robot {robot.name!r} is a {robot.kind.value}: {doing} are not yet driven end to end on that kind "
            f"(ready: {', '.join(ready)}), so nothing is started; use a {' or '.join(ready)} robot"
        )


def take_turn(db: Session, robot_id: int) -> None:
    """Make the rest of this transaction exclusive among those that give the robot an owner (a scan's start, a
    teach session's start): each checks that the other has none, and two checks made at once would both pass
    (each sees the other's row only once it is committed). Call before reading what the check reads."""
    serialize_writes(db, f"robot-owner:{robot_id}")


def active_scan_id(db: Session, robot_id: int) -> int | None:
    return db.scalar(select(Scan.id).where(Scan.robot_id == robot_id, Scan.state.in_(ACTIVE_SCAN_STATES)))


def recording_session_id(db: Session, robot_id: int) -> int | None:
    return db.scalar(
        select(DemonstrationSession.id).where(
            DemonstrationSession.robot_id == robot_id, DemonstrationSession.state == SessionState.recording
        )
    )


def stop_latch_of(robot: Robot) -> StopLatch | None:
    """The robot's latched stop (see ``backend.services.stop_latch``), or None when it may start."""
    if robot.stop_latched_at is None:
        return None
    return StopLatch(reason=robot.stop_reason or "stopped", at=robot.stop_latched_at, scan_id=robot.stop_scan_id)


def current_calibrations(robot: Robot) -> CurrentCalibrations:
    """Summaries of the calibration documents the robot's scans are given now."""
    documents = {k: robot.calibration.get(k) for k in CALIBRATION_DOCUMENT_KEYS}
    return CurrentCalibrations(**{k: CalibrationSummary.of(d) for k, d in documents.items() if d is not None})


def _updated_calibration(robot: Robot, body: Calibration) -> dict[str, Any]:
    """The measured values of ``body``, with the robot's calibration documents as they are (see ``Calibration``)."""
    for key in CALIBRATION_DOCUMENT_KEYS:
        given, current = getattr(body, key), robot.calibration.get(key)
        if given is not None and given != current:
            raise InvalidInput(
                f"calibration.{key}",
                "(a changed document)",
                f"a {key} calibration is submitted with POST /api/v1/robots/{robot.id}/calibrations (validated, "
                "versioned); an update leaves it as it is: send it unchanged or leave it out",
            )
    measured = body.model_dump(exclude_none=True, exclude=set(CALIBRATION_DOCUMENT_KEYS))
    return {**measured, **{k: robot.calibration[k] for k in CALIBRATION_DOCUMENT_KEYS if k in robot.calibration}}


def _refuse_rename_if_calibrated(robot: Robot, name: str) -> None:
    """A calibration document names its arm (``parse_calibration`` refuses another's), so a renamed robot would
    refuse its own calibrations at the next scan; the name of a calibrated robot stays."""
    kinds = [k for k in CALIBRATION_DOCUMENT_KEYS if k in robot.calibration]
    if kinds:
        raise InvalidInput(
            "name",
            name,
            f"robot {robot.name!r} has {' and '.join(kinds)} calibrations made under its name, and a calibration "
            "belongs to the arm it names; keep the name",
        )


def slicer_stream_params(robot: Robot) -> dict[str, Any] | None:
    """What a scan's worker builds its ``SlicerStreamConfig`` from (its fields), or None when the stream is off."""
    stream = robot.slicer_stream
    return dict(stream) if stream and stream.get("enabled") else None


def _refuse_port_taken(db: Session, robot: Robot, stream: SlicerStreamSettings) -> None:
    """Two robots scanning at once each open their stream on this machine: one port cannot serve both, and the
    second scan's stream would fail to open."""
    if not stream.enabled:
        return
    for other in db.scalars(select(Robot).where(Robot.id != robot.id)):
        theirs = slicer_stream_params(other)
        if theirs is not None and theirs.get("port") == stream.port:
            raise Conflict(
                f"slicer_stream.port={stream.port} is taken: robot {other.name!r} streams to 3D Slicer on it, and "
                "two robots' streams cannot listen on one port; choose another port"
            )


def public(db: Session, robot: Robot) -> RobotPublic:
    scan_id, session_id = active_scan_id(db, robot.id), recording_session_id(db, robot.id)
    latched = stop_latch_of(robot)
    activity = "scanning" if scan_id else "teaching" if session_id else "stopped" if latched else "idle"
    return RobotPublic.model_validate(
        {
            **{c: getattr(robot, c) for c in ("id", "name", "kind", "address", "calibration", "created_at")},
            "activity": activity,
            "active_scan_id": scan_id,
            "recording_session_id": session_id,
            "stop_latched": latched,
            "calibrations": current_calibrations(robot),
            "slicer_stream": robot.slicer_stream or {},
        }
    )


def create(db: Session, body: RobotCreate, by: User) -> RobotPublic:
    if db.scalar(select(Robot.id).where(Robot.name == body.name)) is not None:
        raise Conflict(f"a robot named {body.name!r} already exists; choose another name")
    for key in CALIBRATION_DOCUMENT_KEYS:
        if getattr(body.calibration, key) is not None:
            raise InvalidInput(
                f"calibration.{key}",
                "(a document)",
                "create the robot first, then submit its calibration with POST /api/v1/robots/{id}/calibrations",
            )
    stream = None if body.slicer_stream is None else body.slicer_stream.model_dump()
    robot = Robot(
        name=body.name,
        kind=body.kind,
        address=body.address,
        calibration=body.calibration.model_dump(exclude_none=True),
        slicer_stream=stream,
    )
    if body.slicer_stream is not None:
        _refuse_port_taken(db, robot, body.slicer_stream)
    db.add(robot)
    db.flush()
    detail = {"kind": body.kind.value, "address": body.address, "slicer_stream": stream}
    audit.record(db, by, "create", "robot", robot.id, detail)
    db.commit()
    return public(db, robot)


def update(db: Session, robot_id: int, body: RobotUpdate, by: User) -> RobotPublic:
    robot = load(db, robot_id)
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    if "address" in changes and robot.kind == RobotKind.sim:
        raise InvalidInput("address", changes["address"], "a sim robot has no address")
    if active_scan_id(db, robot_id) or recording_session_id(db, robot_id):
        raise RobotBusy(f"robot {robot.name!r} is in use; change it when it is idle")
    calibration = None if body.calibration is None else _updated_calibration(robot, body.calibration)
    if "name" in changes and changes["name"] != robot.name:
        _refuse_rename_if_calibrated(robot, changes["name"])
        if db.scalar(select(Robot.id).where(Robot.name == changes["name"])) is not None:
            raise Conflict(f"a robot named {changes['name']!r} already exists; choose another name")
        robot.name = changes["name"]
    if "address" in changes:
        robot.address = changes["address"]
    if calibration is not None:
        robot.calibration = calibration
    detail: dict[str, Any] = {"fields": sorted(changes)}
    if body.slicer_stream is not None:
        _refuse_port_taken(db, robot, body.slicer_stream)
        detail["slicer_stream"] = {"from": robot.slicer_stream, "to": body.slicer_stream.model_dump()}
        robot.slicer_stream = body.slicer_stream.model_dump()
    audit.record(db, by, "update", "robot", robot.id, detail)
    db.commit()
    return public(db, robot)


def delete(db: Session, robot_id: int, by: User) -> None:
    robot = load(db, robot_id)
    used = db.scalar(select(func.count()).select_from(Scan).where(Scan.robot_id == robot_id)) or 0
    sessions = (
        db.scalar(
            select(func.count()).select_from(DemonstrationSession).where(DemonstrationSession.robot_id == robot_id)
        )
        or 0
    )
    if used or sessions:
        raise InUse(f"robot {robot.name!r} has {used} scan(s) and {sessions} teach session(s); it stays on record")
    db.delete(robot)
    audit.record(db, by, "delete", "robot", robot_id, {"name": robot.name})
    db.commit()


def list_robots(db: Session, *, limit: int, offset: int) -> Page[RobotPublic]:
    total = db.scalar(select(func.count()).select_from(Robot)) or 0
    rows = db.scalars(select(Robot).order_by(Robot.id).limit(limit).offset(offset)).all()
    return Page(items=[public(db, r) for r in rows], total=total, limit=limit, offset=offset)
