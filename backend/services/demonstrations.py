"""Teach sessions and their demonstrations (files in the recorder's format, ``sonospine.demo/1``)."""

from __future__ import annotations

import json
from typing import Any

from pydantic import ValidationError
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.tables import (
    Demonstration as DemonstrationRow,
)
from backend.db.tables import (
    DemonstrationSession,
    Patient,
    RobotKind,
    SessionState,
    User,
)
from backend.errors import InvalidInput, InvalidTransition, NotFound, RobotBusy, RobotStopped
from backend.schemas.common import Page
from backend.schemas.demonstrations import DemonstrationDocument, DemonstrationPublic, SessionCreate, SessionPublic
from backend.services import audit, robots, stop_latch
from controller.impedance.demonstration import DEMO_SCHEMA, Demonstration, from_document, to_document
from controller.impedance.errors import DemonstrationError


def load_session(db: Session, session_id: int) -> DemonstrationSession:
    session = db.get(DemonstrationSession, session_id)
    if session is None:
        raise NotFound("teach session", session_id)
    return session


def _count(db: Session, session_id: int) -> int:
    query = select(func.count()).select_from(DemonstrationRow).where(DemonstrationRow.session_id == session_id)
    return db.scalar(query) or 0


def session_public(db: Session, session: DemonstrationSession) -> SessionPublic:
    out = SessionPublic.model_validate(session)
    out.demonstrations = _count(db, session.id)
    return out


def start_session(db: Session, body: SessionCreate, by: User) -> SessionPublic:
    robot = robots.load(db, body.robot_id)
    robots.check_ready(robot, "teach")
    robots.take_turn(db, robot.id)
    if body.patient_id is not None:
        _check_patient(db, body.patient_id, body.patient_mrn or "", by)
    scan_id = robots.active_scan_id(db, robot.id)
    if scan_id is not None:
        raise RobotBusy(f"robot {robot.name!r} is running scan {scan_id}; teach mode needs an idle robot")
    session = DemonstrationSession(
        robot_id=robot.id,
        technician_id=by.id,
        subject_kind=body.subject_kind,
        phantom_name=body.phantom_name,
        patient_id=body.patient_id,
        state=SessionState.recording,
        notes=body.notes,
    )
    db.add(session)
    try:
        db.flush()
        stop_latch.ensure_clear(db, robot.id)  # after a stop, teach mode waits for the acknowledgement too
    except IntegrityError as e:
        db.rollback()
        raise RobotBusy(f"robot {robot.name!r} is already recording a teach session; stop that one first") from e
    except RobotStopped:
        db.rollback()
        raise
    audit.record(db, by, "start", "teach_session", session.id, {"robot_id": robot.id})
    db.commit()
    return session_public(db, session)


def _check_patient(db: Session, patient_id: int, mrn: str, by: User) -> None:
    """Both identifiers must name one patient. An unknown id and a wrong MRN get the same answer (audited), so a
    technician, who sees no patient records, cannot learn from it which patient ids exist."""
    patient = db.get(Patient, patient_id)
    if patient is None or patient.mrn != mrn:
        audit.record(db, by, "refused", "teach_session", None, {"reason": "patient identifiers do not match"})
        db.commit()
        raise InvalidInput(
            "patient_mrn",
            "(not shown)",
            "patient_id and patient_mrn must name the same patient; check both on the patient's wristband or with "
            "the clinician",
        )


def stop_session(db: Session, session_id: int, by: User | None, reason: str = "stopped") -> SessionPublic:
    session = load_session(db, session_id)
    if session.state != SessionState.recording:
        raise InvalidTransition(f"teach session {session_id} is already stopped")
    session.state, session.stopped_at = SessionState.stopped, utcnow()
    audit.record(db, by, "stop", "teach_session", session.id, {"reason": reason}, username="system")
    db.commit()
    return session_public(db, session)


def list_sessions(db: Session, *, limit: int, offset: int, robot_id: int | None) -> Page[SessionPublic]:
    query = select(DemonstrationSession)
    if robot_id is not None:
        query = query.where(DemonstrationSession.robot_id == robot_id)
    total = db.scalar(query.with_only_columns(func.count(), maintain_column_froms=True).order_by(None)) or 0
    rows = db.scalars(query.order_by(DemonstrationSession.id.desc()).limit(limit).offset(offset)).all()
    return Page(items=[session_public(db, s) for s in rows], total=total, limit=limit, offset=offset)


def parse(document: dict[str, Any]) -> Demonstration:
    """Validate a ``sonospine.demo/1`` document as the recorder wrote it, within the physical bounds of a
    demonstration (``DemonstrationDocument``); ``InvalidInput`` says what is wrong."""
    try:
        DemonstrationDocument.model_validate(document)
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        message = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        raise InvalidInput("document", document.get("schema"), f"{where + ': ' if where else ''}{message}") from e
    try:
        demo = from_document(document, where="demonstration")
        demo.validate(where="demonstration")
    except DemonstrationError as e:
        raise InvalidInput("document", document.get("schema"), f"{e} (format {DEMO_SCHEMA})") from e
    return demo


def add(
    db: Session, store: ArtifactStore, session_id: int, demo: Demonstration, by: User | None
) -> DemonstrationPublic:
    session = load_session(db, session_id)
    if session.state != SessionState.recording:
        raise InvalidTransition(f"teach session {session_id} is stopped; start a new session to record more")
    seq = _count(db, session_id) + 1
    data = json.dumps(to_document(demo), allow_nan=False).encode()
    stored = store.put(f"demonstrations/{session_id}/{seq:03d}.demo.json", data)  # file first, then the row
    row = DemonstrationRow(
        session_id=session_id,
        seq=seq,
        format=DEMO_SCHEMA,
        artifact_path=stored.relpath,
        sha256=stored.sha256,
        size_bytes=stored.size_bytes,
        samples=demo.n_samples,
        duration_s=demo.duration_s,
    )
    db.add(row)
    db.flush()
    audit.record(db, by, "create", "demonstration", row.id, {"session_id": session_id, "seq": seq})
    db.commit()
    return DemonstrationPublic.model_validate(row)


def simulate(
    db: Session, store: ArtifactStore, session_id: int, count: int, seed: int, by: User
) -> list[DemonstrationPublic]:
    """Demonstrations by the simulated expert (sim robots only): the teach mode of the simulation."""
    from controller.impedance.expert import SimulatedExpert

    session = load_session(db, session_id)
    robot = robots.load(db, session.robot_id)
    if robot.kind != RobotKind.sim:
        raise InvalidInput("robot_id", robot.id, f"robot {robot.name!r} is real; simulated demonstrations need sim")
    expert = SimulatedExpert(seed=seed)
    first = _count(db, session_id)
    out = []
    for m in range(count):
        demo = expert.demonstration(first + m, robot=robot.name, phantom=session.phantom_name or "parametric-back")
        out.append(add(db, store, session_id, demo, by))
    return out


def load_row(db: Session, demonstration_id: int) -> DemonstrationRow:
    row = db.get(DemonstrationRow, demonstration_id)
    if row is None:
        raise NotFound("demonstration", demonstration_id)
    return row


def list_demonstrations(db: Session, session_id: int) -> list[DemonstrationPublic]:
    load_session(db, session_id)
    rows = db.scalars(
        select(DemonstrationRow).where(DemonstrationRow.session_id == session_id).order_by(DemonstrationRow.seq)
    )
    return [DemonstrationPublic.model_validate(r) for r in rows]


def load_for_fit(db: Session, store: ArtifactStore, session_id: int, ids: list[int]) -> list[Demonstration]:
    rows = {r.id: r for r in db.scalars(select(DemonstrationRow).where(DemonstrationRow.id.in_(ids)))}
    demos = []
    for demo_id in ids:
        row = rows.get(demo_id)
        if row is None:
            raise NotFound("demonstration", demo_id)
        if row.session_id != session_id:
            raise InvalidInput(
                "demonstration_ids", demo_id, f"it belongs to session {row.session_id}, not {session_id}"
            )
        demos.append(from_document(json.loads(store.read(row.artifact_path)), where=f"demonstration {demo_id}"))
    return demos
