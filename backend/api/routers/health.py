"""Health: a bare liveness probe anyone may call, and the details (database, schema, activity) for signed-in users."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter
from pydantic import BaseModel
from sqlalchemy import text

from backend.api.deps import AnyUser, SessionDep, StateDep
from backend.db import migrate

router = APIRouter(tags=["health"])


class Liveness(BaseModel):
    status: Literal["ok"]


class Health(BaseModel):
    status: str
    database: str
    schema_revision: str | None
    active_scans: int


@router.get("/health", response_model=Liveness)
async def liveness() -> Liveness:
    """The process answers (for load balancers and container health checks). Says nothing else."""
    return Liveness(status="ok")


@router.get("/health/details", response_model=Health)
def health(db: SessionDep, state: StateDep, _: AnyUser) -> Health:
    """The database answers, its schema revision, and how many scans are running."""
    db.execute(text("SELECT 1"))
    return Health(
        status="ok",
        database=state.engine.dialect.name,
        schema_revision=migrate.current_revision(state.engine),
        active_scans=len(state.supervisor.active_scan_ids()),
    )
