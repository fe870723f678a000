from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse

from backend.api.deps import IdPath, Limit, Offset, SessionDep, StateDep, Teacher
from backend.schemas.common import MAX_ID, Page
from backend.schemas.demonstrations import (
    DemonstrationDocument,
    DemonstrationPublic,
    SessionCreate,
    SessionPublic,
    SimulateDemonstrations,
)
from backend.services import demonstrations

router = APIRouter(prefix="/demonstrations", tags=["demonstrations"])


@router.get("/sessions", response_model=Page[SessionPublic])
def list_sessions(
    db: SessionDep,
    _: Teacher,
    robot_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[SessionPublic]:
    return demonstrations.list_sessions(db, limit=limit, offset=offset, robot_id=robot_id)


@router.post("/sessions", response_model=SessionPublic, status_code=201)
def start_session(body: SessionCreate, db: SessionDep, by: Teacher) -> SessionPublic:
    """Start a teach session: the robot is in teach mode until the session is stopped."""
    return demonstrations.start_session(db, body, by)


@router.get("/sessions/{session_id}", response_model=SessionPublic)
def get_session(session_id: IdPath, db: SessionDep, _: Teacher) -> SessionPublic:
    return demonstrations.session_public(db, demonstrations.load_session(db, session_id))


@router.post("/sessions/{session_id}/stop", response_model=SessionPublic)
def stop_session(session_id: IdPath, db: SessionDep, by: Teacher) -> SessionPublic:
    return demonstrations.stop_session(db, session_id, by)


@router.get("/sessions/{session_id}/demonstrations", response_model=list[DemonstrationPublic])
def list_demonstrations(session_id: IdPath, db: SessionDep, _: Teacher) -> list[DemonstrationPublic]:
    return demonstrations.list_demonstrations(db, session_id)


@router.post("/sessions/{session_id}/demonstrations", response_model=DemonstrationPublic, status_code=201)
def add_demonstration(
    session_id: IdPath,
    document: DemonstrationDocument,
    db: SessionDep,
    by: Teacher,
    app: StateDep,
) -> DemonstrationPublic:
    """One demonstration in the recorder's format, sonospine.demo/1, within physical bounds (force below the
    safety stop, the probe within reach at hand-guiding speed, at most 300 s); the body may be up to 6 MiB."""
    return demonstrations.add(db, app.store, session_id, demonstrations.parse(document.document()), by)


@router.post("/sessions/{session_id}/simulate", response_model=list[DemonstrationPublic], status_code=201)
def simulate_demonstrations(
    session_id: IdPath, body: SimulateDemonstrations, db: SessionDep, by: Teacher, app: StateDep
) -> list[DemonstrationPublic]:
    """Record demonstrations in simulation with the seeded simulated expert (sim robots only)."""
    return demonstrations.simulate(db, app.store, session_id, body.count, body.seed, by)


@router.get("/{demonstration_id}", response_model=DemonstrationPublic)
def get_demonstration(demonstration_id: IdPath, db: SessionDep, _: Teacher) -> DemonstrationPublic:
    return DemonstrationPublic.model_validate(demonstrations.load_row(db, demonstration_id))


@router.get(
    "/{demonstration_id}/file", response_class=FileResponse, responses={200: {"content": {"application/json": {}}}}
)
def get_demonstration_file(demonstration_id: IdPath, db: SessionDep, _: Teacher, app: StateDep) -> FileResponse:
    row = demonstrations.load_row(db, demonstration_id)
    return FileResponse(app.store.path(row.artifact_path), media_type="application/json")
