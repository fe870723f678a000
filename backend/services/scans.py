"""Scans: validated before anything moves, run by a supervised worker, recorded as they go.

A scan that had started and ends ``aborted`` latches its robot's stop in the same transaction (see
``backend.services.stop_latch``): the next scan on that robot waits for a person's acknowledgement.

States: ``queued`` → (start) ``running`` → (stop/abort, or the job ends) ``stopping`` → ``done`` | ``aborted``.
A scan stays ``stopping`` until its worker has exited, so the robot stays locked (one active scan per robot,
enforced by a unique partial index) while the probe is still retracting.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

from pydantic import TypeAdapter
from pydantic_core import to_json
from sqlalchemy import and_, case, func, literal, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload, undefer

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.tables import (
    ACTIVE_SCAN_STATES,
    FINAL_SCAN_STATES,
    DemonstrationSession,
    ForceSource,
    GainModel,
    GainModelState,
    Robot,
    Scan,
    ScanArtifact,
    ScanEvent,
    ScanEventKind,
    ScanState,
    SessionState,
    User,
)
from backend.errors import InvalidInput, InvalidTransition, NotFound, RobotBusy, RobotStopped
from backend.schemas.common import Page
from backend.schemas.scans import ScanCreate, ScanPublic, ScanSummary
from backend.services import audit, depth_snapshots, patients, presets, robots, stop_latch
from controller.sensing.marks import region_to_json


@dataclass(frozen=True)
class RunPlan:
    """What the supervisor needs to launch a scan's worker."""

    scan_id: int
    robot_id: int
    job: str
    params: dict[str, Any]


def load(db: Session, scan_id: int, *, with_details: bool = False) -> Scan:
    query = select(Scan).where(Scan.id == scan_id)
    if with_details:
        query = query.options(undefer(Scan.report), selectinload(Scan.events), selectinload(Scan.artifacts))
    scan = db.scalar(query)
    if scan is None:
        raise NotFound("scan", scan_id)
    return scan


def _approved_gain_model(db: Session, gain_model_id: int) -> GainModel:
    model = db.get(GainModel, gain_model_id)
    if model is None:
        raise NotFound("gain model", gain_model_id)
    if model.state != GainModelState.ready or model.approved_at is None:
        raise InvalidInput(
            "gain_model_id",
            gain_model_id,
            f"gain model {model.name!r} is {model.state}, not approved; approve it first",
        )
    return model


def _robot(db: Session, robot_id: int) -> Robot:
    robot = db.get(Robot, robot_id)
    if robot is None:
        raise NotFound("robot", robot_id)
    return robot


def create(db: Session, body: ScanCreate, by: User, *, ceiling_n: float, job: str, store: ArtifactStore) -> ScanPublic:
    patient = patients.load(db, body.patient_id)
    robots.check_ready(_robot(db, body.robot_id), "scan", job)
    marks = body.region_marks
    region = depth_snapshots.region_of(store, body.robot_id, marks, by) if marks is not None else None
    if body.gain_model_id is not None:
        _approved_gain_model(db, body.gain_model_id)
    preset = presets.load(db, body.preset_id) if body.preset_id is not None else None
    if preset is not None and body.target_force_n is None and not preset.bmi_min <= patient.bmi < preset.bmi_max:
        raise InvalidInput(
            "preset_id",
            body.preset_id,
            f"preset {preset.name!r} covers BMI {preset.bmi_min:g}–{preset.bmi_max:g} but the patient's BMI is "
            f"{patient.bmi:.1f}; choose the matching preset or give target_force_n explicitly",
        )
    force_n = body.target_force_n if body.target_force_n is not None else preset.target_force_n  # type: ignore[union-attr]
    presets.check_force(force_n, ceiling_n)
    scan = Scan(
        patient_id=patient.id,
        robot_id=body.robot_id,
        preset_id=body.preset_id,
        gain_model_id=body.gain_model_id,
        target_force_n=force_n,
        force_source=ForceSource.explicit if body.target_force_n is not None else ForceSource.preset,
        job=job,
        state=ScanState.queued,
        created_by_id=by.id,
        accession_number=body.accession_number or None,
        requested_procedure_id=body.requested_procedure_id or None,
        study_instance_uid=body.study_instance_uid or None,
    )
    db.add(scan)
    db.flush()
    _event(db, scan.id, ScanEventKind.state, ScanState.queued, f"created by {by.username}")
    if region is not None and marks is not None:
        _event(
            db,
            scan.id,
            ScanEventKind.command,
            None,
            f"scan region {region.start_level}–{region.end_level} ({region.length_mm:.0f} mm) marked by "
            f"{by.username} on depth image {marks.snapshot_id}",
            data={REGION_KEY: dict(region_to_json(region)), "snapshot_id": marks.snapshot_id},
        )
    audit.record(db, by, "create", "scan", scan.id, {"patient_id": patient.id, "target_force_n": force_n})
    db.commit()
    return public(db, scan.id)


REGION_KEY = "region"  # the marked region, in the data of the scan's event that recorded it


def _marked_region(db: Session, scan_id: int) -> dict[str, Any] | None:
    """The region a person marked for the scan (kept in its events, see ``create``), or None: the simulated
    technician marks it when the scan starts."""
    events = db.scalars(
        select(ScanEvent)
        .where(ScanEvent.scan_id == scan_id, ScanEvent.kind == ScanEventKind.command)
        .order_by(ScanEvent.id)
    ).all()
    marked = (e.data for e in events if {REGION_KEY, "snapshot_id"} <= set(e.data or {}))  # not a worker's event
    return next((dict(data[REGION_KEY]) for data in marked), None)


def _event(
    db: Session,
    scan_id: int,
    kind: ScanEventKind,
    state: str | None,
    message: str,
    *,
    time_s: float | None = None,
    data: dict[str, Any] | None = None,
) -> None:
    db.add(ScanEvent(scan_id=scan_id, kind=kind, state=state, message=message, time_s=time_s, data=data or {}))


def _busy_message(db: Session, robot_id: int) -> str:
    other = db.scalar(select(Scan.id).where(Scan.robot_id == robot_id, Scan.state.in_(ACTIVE_SCAN_STATES)))
    if other is not None:
        return f"robot {robot_id} is running scan {other}; wait for it to end or stop it"
    return f"robot {robot_id} is in a teach session; stop the recording first"


def begin(db: Session, scan_id: int, by: User, *, ceiling_n: float) -> RunPlan:
    """Mark the scan running (the database refuses a second active scan on the robot) and return its plan."""
    scan = load(db, scan_id)
    robots.take_turn(db, scan.robot_id)
    db.refresh(scan)  # as it is now that this start has its turn (a second start of it sees it running)
    if scan.state != ScanState.queued:
        raise InvalidTransition(f"scan {scan_id} is {scan.state}; only a queued scan can be started")
    presets.check_force(scan.target_force_n, ceiling_n)  # the ceiling may have been lowered since
    gains_file = None
    if scan.gain_model_id is not None:
        gains_file = _approved_gain_model(db, scan.gain_model_id).gains_path
    robot = _robot(db, scan.robot_id)
    robots.check_ready(robot, "scan", scan.job)
    teaching = db.scalar(
        select(DemonstrationSession.id).where(
            DemonstrationSession.robot_id == robot.id, DemonstrationSession.state == SessionState.recording
        )
    )
    if teaching is not None:
        raise RobotBusy(_busy_message(db, robot.id))
    scan.state = ScanState.running
    scan.started_at = utcnow()
    _event(db, scan.id, ScanEventKind.command, ScanState.running, f"started by {by.username}")
    audit.record(db, by, "start", "scan", scan.id)
    try:
        db.flush()  # the active-scan index first, then the latch: a scan ending aborted meanwhile is seen
        stop_latch.ensure_clear(db, robot.id)
        db.commit()
    except IntegrityError as e:
        db.rollback()
        raise RobotBusy(_busy_message(db, robot.id)) from e
    except RobotStopped:
        db.rollback()
        raise
    params = {
        "scan_id": scan.id,
        "target_force_n": scan.target_force_n,
        "gains_file": gains_file,  # relative to the artifact store; the runner makes it absolute
        "robot": {
            "kind": robot.kind.value,
            "name": robot.name,
            "address": robot.address,
            "calibration": robot.calibration,
            "slicer_stream": robots.slicer_stream_params(robot),  # None: off
        },
    }
    region = _marked_region(db, scan.id)
    if region is not None:  # without one the job's world marks it (the simulated technician), as before
        params["region"] = region
    return RunPlan(scan.id, robot.id, scan.job, params)


def request_stop(db: Session, scan_id: int, by: User | None, *, abort: bool, reason: str) -> ScanState:
    """Record a stop or abort (the caller forwards it to the worker); returns the scan's state afterwards.

    Conditional updates, not read-modify-write: a worker finishing at the same moment can't be overwritten.
    A queued scan (nothing moving) is aborted at once.
    """
    scan = load(db, scan_id)
    who = by.username if by else "system"
    queued = db.execute(
        update(Scan)
        .where(Scan.id == scan_id, Scan.state == ScanState.queued)
        .values(state=ScanState.aborted, abort_reason=reason, ended_at=utcnow())
    )
    if _rowcount(queued):
        _event(db, scan_id, ScanEventKind.state, ScanState.aborted, f"{reason} (by {who}, before it started)")
        new_state = ScanState.aborted
    else:
        values: dict[str, Any] = {"state": ScanState.stopping}
        if abort:
            values["abort_reason"] = func.coalesce(Scan.abort_reason, reason)
        active = db.execute(update(Scan).where(Scan.id == scan_id, Scan.state.in_(ACTIVE_SCAN_STATES)).values(**values))
        if not _rowcount(active):
            db.rollback()
            raise InvalidTransition(f"scan {scan_id} is already {load(db, scan_id).state}")
        _event(db, scan_id, ScanEventKind.command, ScanState.stopping, f"{'abort' if abort else 'stop'}: {reason}")
        new_state = ScanState.stopping
    audit.record(db, by, "abort" if abort else "stop", "scan", scan.id, {"reason": reason}, username=who)
    db.commit()
    return new_state


def _rowcount(result: Any) -> int:
    return int(getattr(result, "rowcount", 0) or 0)


# Called from the supervisor with the worker's events ----------------------------------------------------------------


def note_command(db: Session, scan_id: int, message: str) -> None:
    """A command that came too late to change the scan's state, kept in its history (the caller commits)."""
    _event(db, scan_id, ScanEventKind.command, None, message)


def record_worker_event(
    db: Session,
    scan_id: int,
    kind: ScanEventKind,
    message: str,
    *,
    state: str | None = None,
    time_s: float | None = None,
    data: dict[str, Any] | None = None,
) -> None:
    _event(db, scan_id, kind, state, message, time_s=time_s, data=data)
    db.commit()


def register_artifact(
    db: Session,
    scan_id: int,
    *,
    name: str,
    relpath: str,
    media_type: str,
    size_bytes: int,
    sha256: str,
    complete: bool,
) -> None:
    existing = db.scalar(select(ScanArtifact).where(ScanArtifact.scan_id == scan_id, ScanArtifact.name == name))
    if existing is None:
        existing = ScanArtifact(scan_id=scan_id, name=name)
        db.add(existing)
    existing.relpath, existing.media_type, existing.size_bytes = relpath, media_type, size_bytes
    existing.sha256, existing.complete = sha256, complete


def finish(
    db: Session, scan_id: int, *, report: dict[str, Any] | None, reason: str | None, may_have_moved: bool = True
) -> ScanState:
    """The worker has exited: ``done`` if it finished (``reason`` None) and nobody aborted it, else ``aborted``.

    An aborted scan latches its robot's stop if the robot may have moved; a worker whose control loop never ran
    (it did not start in time, another worker held the robot) never commanded it, and nothing is latched.

    One conditional UPDATE, so it is atomic with respect to a concurrent stop/abort and runs at most once.
    """
    values: dict[str, Any] = {
        "ended_at": utcnow(),
        "state": case(
            (and_(Scan.abort_reason.is_(None), literal(reason is None)), ScanState.done.value),
            else_=ScanState.aborted.value,
        ),
        "abort_reason": func.coalesce(Scan.abort_reason, reason),
    }
    if report is not None:
        cobb = report.get("max_cobb_estimate_deg")
        values["report"] = report
        values["max_cobb_estimate_deg"] = float(cobb) if isinstance(cobb, int | float) else None
    result = db.execute(update(Scan).where(Scan.id == scan_id, Scan.state.not_in(FINAL_SCAN_STATES)).values(**values))
    db.flush()
    scan = load(db, scan_id)
    db.refresh(scan)
    if _rowcount(result):
        stopped = report is not None and report.get("stopped")
        message = (
            scan.abort_reason if scan.state == ScanState.aborted else "stopped and retracted" if stopped else "finished"
        )
        _event(db, scan_id, ScanEventKind.state, scan.state, message or "aborted")
        if scan.state == ScanState.aborted and scan.started_at is not None and may_have_moved:
            stop_latch.latch(db, scan.robot_id, scan_id, scan.abort_reason or "aborted")
    db.commit()
    return scan.state


# Reading --------------------------------------------------------------------------------------------------------------


def public(db: Session, scan_id: int) -> ScanPublic:
    return ScanPublic.model_validate(load(db, scan_id, with_details=True))


def get(db: Session, scan_id: int, by: User) -> ScanPublic:
    result = public(db, scan_id)
    audit.record_read(db, by, "scan", scan_id, patient_id=result.patient_id)
    return result


_SUMMARY_COLUMNS = tuple(getattr(Scan, name) for name in ScanSummary.model_fields)
_SUMMARIES = TypeAdapter(list[ScanSummary])


def list_scans(
    db: Session,
    by: User,
    *,
    limit: int,
    offset: int,
    patient_id: int | None = None,
    robot_id: int | None = None,
    state: ScanState | None = None,
    since: dt.datetime | None = None,
) -> ScanPage:
    """Newest first. Reads only the summary columns (never the report), in one query plus a count."""
    filters = []
    if patient_id is not None:
        filters.append(Scan.patient_id == patient_id)
    if robot_id is not None:
        filters.append(Scan.robot_id == robot_id)
    if state is not None:
        filters.append(Scan.state == state)
    if since is not None:
        filters.append(Scan.created_at >= since)
    total = db.scalar(select(func.count()).select_from(Scan).where(*filters)) or 0
    query = select(*_SUMMARY_COLUMNS).where(*filters).order_by(Scan.id.desc()).limit(limit).offset(offset)
    result = db.connection().execute(query)  # Core, plain tuples: a third of the ORM path's cost per row
    keys = list(result.keys())
    rows = [dict(zip(keys, row, strict=True)) for row in result.all()]
    audit.record_read(db, by, "scan", None, patient_id=patient_id, returned=len(rows))
    return ScanPage(rows=rows, total=total, limit=limit, offset=offset)


@dataclass(frozen=True)
class ScanPage:
    """A page of scan summaries as plain rows of ``ScanSummary``'s columns.

    The list is the console's busiest read; its rows come from our own columns, so they are serialised
    straight to JSON (``to_json``) instead of being validated into models first. ``page()`` gives the models.
    """

    rows: list[dict[str, Any]]
    total: int
    limit: int
    offset: int

    def json(self) -> bytes:
        return to_json({"items": self.rows, "total": self.total, "limit": self.limit, "offset": self.offset})

    def page(self) -> Page[ScanSummary]:
        items = _SUMMARIES.validate_python(self.rows)
        return Page(items=items, total=self.total, limit=self.limit, offset=self.offset)


def artifact(db: Session, scan_id: int, name: str) -> ScanArtifact:
    load(db, scan_id)
    row = db.scalar(select(ScanArtifact).where(ScanArtifact.scan_id == scan_id, ScanArtifact.name == name))
    if row is None:
        raise NotFound(f"artifact of scan {scan_id}", name)
    return row
