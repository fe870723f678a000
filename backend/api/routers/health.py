from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel
from sqlalchemy import text

from backend.api.deps import SessionDep, StateDep
from backend.db import migrate

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    database: str
    schema_revision: str | None
    active_scans: int


@router.get("/health", response_model=Health)
def health(db: SessionDep, state: StateDep) -> Health:
    db.execute(text("SELECT 1"))
    return Health(
        status="ok",
        database=state.engine.dialect.name,
        schema_revision=migrate.current_revision(state.engine),
        active_scans=len(state.supervisor.active_scan_ids()),
    )
