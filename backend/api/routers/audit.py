from __future__ import annotations

from typing import Annotated, Literal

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
    until: Annotated[UtcTimestamp | None, Query(description="entries before this time (exclusive)")] = None,
    action: Annotated[str | None, Query(max_length=32, pattern=r"^[a-z_-]+$")] = None,
    outcome: Annotated[
        Literal["ok", "refused"] | None, Query(description="refused: turned down, nothing changed")
    ] = None,
    who: Annotated[str | None, Query(max_length=64, description="part of the user name")] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[AuditEventPublic]:
    """Newest first. Refused requests (403s, refused sign-offs, invalid filters) are entries with outcome "refused"."""
    return audit.list_events(
        db,
        limit=limit,
        offset=offset,
        resource=resource,
        resource_id=resource_id,
        user_id=user_id,
        since=since,
        until=until,
        action=action,
        outcome=outcome,
        who=who,
    )
