from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import AdminOnly, Limit, Offset, SessionDep
from backend.schemas.audit import AuditEventPublic
from backend.schemas.common import MAX_ID, Page, UtcTimestamp
from backend.services import audit

router = APIRouter(prefix="/audit", tags=["audit"])


@router.get("", response_model=Page[AuditEventPublic])
def list_audit_events(
    db: SessionDep,
    _: AdminOnly,
    resource: Annotated[str | None, Query(max_length=32, pattern=r"^[a-z_-]+$")] = None,
    resource_id: Annotated[str | None, Query(max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")] = None,
    user_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    since: UtcTimestamp | None = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[AuditEventPublic]:
    return audit.list_events(
        db, limit=limit, offset=offset, resource=resource, resource_id=resource_id, user_id=user_id, since=since
    )
