"""A robot's calibrations: submitting one (it becomes the next version and the current one) and the history.

The controller's ``parse_calibration`` judges a document (schema, kind, that it names this robot, the physical
ranges); this module adds what a stored record needs besides: each field of the type the dataclass declares (the
controller trusts its own files, the backend does not trust a request), texts of bounded length, and a document
JSON can hold (no NaN). The stored document is the parsed calibration written out again with its version, so the
worker is given exactly what was checked and ``RobotRecord.from_params`` reads back the same calibration.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import functools
import math
import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, create_model
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.tables import CalibrationKind, Robot, RobotCalibration, User
from backend.errors import CalibrationRefused, RobotBusy
from backend.schemas.calibrations import CalibrationSummary, RobotCalibrationPublic
from backend.schemas.common import Page
from backend.services import audit, robots
from controller.errors import CalibrationError
from controller.sensing.calibration import CameraCalibration, ProbeCalibration, parse_calibration

MAX_TEXT_CHARS = 500  # robot, probe, camera, method, created_at: names and a sentence, not documents

AnyCalibration = ProbeCalibration | CameraCalibration


KINDS: dict[str, type[AnyCalibration]] = {"probe": ProbeCalibration, "camera": CameraCalibration}


@functools.cache
def _field_types(kind: str) -> type[BaseModel]:
    """A strict model of the dataclass's fields: ``"0.08"`` is not a lag, ``640.5`` not a width, ``null`` not a
    spacing. A field left out is not checked here: the dataclass's default applies."""
    cls = KINDS[kind]
    hints = typing.get_type_hints(cls)
    fields: dict[str, Any] = {f.name: (hints[f.name], None) for f in dataclasses.fields(cls)}
    return create_model(f"{cls.__name__}Fields", __config__=ConfigDict(strict=True), **fields)


def _check_fields(document: dict[str, Any]) -> None:
    """Each field of the type its dataclass declares, texts of bounded length (before ``parse_calibration``, whose
    own checks assume the types)."""
    kind = document.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        return  # parse_calibration names what is wrong with the schema or the kind
    values = {k: v for k, v in document.items() if k not in ("schema", "kind")}
    if isinstance(values.get("T_robot_camera"), list):  # JSON has no tuples; the rows are checked as they come
        values["T_robot_camera"] = tuple(tuple(r) if isinstance(r, list) else r for r in values["T_robot_camera"])
    try:
        _field_types(kind).model_validate(values)
    except ValidationError as e:
        error = e.errors()[0]
        field = ".".join(str(part) for part in error["loc"])
        raise CalibrationRefused(f"{kind} calibration {field}={error['input']!r}: {error['msg'].lower()}") from e
    for name, value in values.items():
        if isinstance(value, str) and len(value) > MAX_TEXT_CHARS:
            raise CalibrationRefused(
                f"{kind} calibration {name} is {len(value)} characters long; at most {MAX_TEXT_CHARS}"
            )


def validated(document: object, robot: Robot) -> AnyCalibration:
    """The calibration ``document`` holds, checked to be ``robot``'s and possible; ``CalibrationRefused`` (422)
    naming the field, the value and what is allowed otherwise."""
    if not isinstance(document, dict):
        kind = type(document).__name__
        raise CalibrationRefused(f"a calibration is a JSON object (sonospine.calibration/1), got a {kind}")
    _check_fields(document)
    try:
        calibration = parse_calibration(document, robot=robot.name)
    except CalibrationError as e:
        raise CalibrationRefused(str(e)) from e
    _check_record_values(calibration)
    return calibration


def _check_record_values(calibration: AnyCalibration) -> None:
    """What the dataclasses leave open and a record cannot hold: a time that is not one, an infinite residual."""
    kind = calibration.to_json()["kind"]
    try:
        dt.datetime.fromisoformat(calibration.created_at)
    except ValueError:
        raise CalibrationRefused(
            f"{kind} calibration created_at={calibration.created_at!r} is not an ISO 8601 time "
            "(e.g. 2026-12-21T10:00:00+00:00)"
        ) from None
    if isinstance(calibration, CameraCalibration):
        residual = calibration.residual_mm
        if math.isinf(residual) or residual < 0:
            raise CalibrationRefused(
                f"camera calibration residual_mm={residual}; a fit's RMS is finite and >= 0 (NaN: not measured)"
            )


def stored_document(calibration: AnyCalibration, version: int) -> dict[str, Any]:
    """``calibration`` as the record keeps it: its ``to_json`` with the stored ``version``."""
    document = dataclasses.replace(calibration, version=version).to_json()
    if isinstance(calibration, CameraCalibration):
        document["T_robot_camera"] = [list(row) for row in calibration.T_robot_camera]
        if not math.isfinite(calibration.residual_mm):
            del document["residual_mm"]  # JSON has no NaN; absent, it reads back as the default (NaN, "not measured")
    return document


def _refuse_if_busy(db: Session, robot: Robot) -> None:
    scan_id, session_id = robots.active_scan_id(db, robot.id), robots.recording_session_id(db, robot.id)
    if scan_id or session_id:
        doing = f"running scan {scan_id}" if scan_id else f"recording teach session {session_id}"
        raise RobotBusy(f"robot {robot.name!r} is {doing}; submit its calibration when it is idle (nothing was stored)")


def submit(db: Session, robot_id: int, document: object, by: User) -> RobotCalibrationPublic:
    """Store ``document`` as the next version of its kind and make it the robot's current one."""
    robot = robots.load(db, robot_id)
    calibration = validated(document, robot)
    kind = CalibrationKind(calibration.to_json()["kind"])
    robots.take_turn(db, robot.id)  # exclusive with a scan's or a teach session's start, and with other submissions
    db.refresh(robot)
    _refuse_if_busy(db, robot)
    previous = db.scalar(
        select(func.max(RobotCalibration.version)).where(
            RobotCalibration.robot_id == robot.id, RobotCalibration.kind == kind
        )
    )
    version = (previous or 0) + 1
    stored = stored_document(calibration, version)
    row = RobotCalibration(robot_id=robot.id, kind=kind, version=version, document=stored, created_by_id=by.id)
    db.add(row)
    robot.calibration = {**robot.calibration, kind.value: stored}  # a new dict, so the JSON column is written
    db.flush()
    summary = CalibrationSummary.of(stored)
    audit.record(
        db,
        by,
        "calibrate",
        "robot",
        robot.id,
        {"kind": kind.value, "version": version, "device": summary.device, "method": summary.method},
    )
    db.commit()
    return _public(row, by.username)


def submitter(db: Session, username: str) -> User:
    """The account a submission from the command line is made as (see ``robots.editor``)."""
    return robots.editor(db, username, "calibrate robots")


def _public(row: RobotCalibration, username: str | None) -> RobotCalibrationPublic:
    return RobotCalibrationPublic(
        id=row.id,
        robot_id=row.robot_id,
        kind=row.kind,
        version=row.version,
        created_at=row.created_at,
        created_by=username,
        summary=CalibrationSummary.of(row.document),
        document=row.document,
    )


def history(
    db: Session, robot_id: int, *, kind: CalibrationKind | None, limit: int, offset: int
) -> Page[RobotCalibrationPublic]:
    """The robot's calibrations, newest first (of one ``kind``, or of both)."""
    robots.load(db, robot_id)
    where = [RobotCalibration.robot_id == robot_id]
    if kind is not None:
        where.append(RobotCalibration.kind == kind)
    total = db.scalar(select(func.count()).select_from(RobotCalibration).where(*where)) or 0
    rows = db.execute(
        select(RobotCalibration, User.username)
        .outerjoin(User, User.id == RobotCalibration.created_by_id)
        .where(*where)
        .order_by(RobotCalibration.id.desc())
        .limit(limit)
        .offset(offset)
    ).all()
    return Page(items=[_public(row, username) for row, username in rows], total=total, limit=limit, offset=offset)
