"""The clinic's worklist: today's and recent scans with their state, patient, robot, operator and review."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query

from backend.api.deps import Limit, Offset, ScanReader, SessionDep
from backend.api.strict_query import known_query
from backend.db.tables import ReviewStatus, ScanState
from backend.schemas.common import MAX_ID, UtcTimestamp
from backend.schemas.worklist import Worklist
from backend.services import worklist
from backend.services.worklist import WorklistFilter

router = APIRouter(prefix="/worklist", tags=["worklist"])

FILTERS = ("since", "until", "state", "review", "robot_id", "patient_id", "reviewer_id", "q", "limit", "offset")
OptionalId = Annotated[int | None, Query(ge=1, le=MAX_ID)]


KnownFilters = Annotated[None, Depends(known_query(*FILTERS))]


@router.get("", response_model=Worklist)
def get_worklist(
    db: SessionDep,
    by: ScanReader,
    _known: KnownFilters,  # after `by`: a refusal is audited with who asked
    since: Annotated[UtcTimestamp | None, Query(description="scans created at or after (ISO 8601)")] = None,
    until: Annotated[UtcTimestamp | None, Query(description="scans created before (ISO 8601, exclusive)")] = None,
    state: Annotated[list[ScanState] | None, Query(description="scan states (repeat for several)")] = None,
    review: Annotated[
        list[ReviewStatus] | None, Query(description="review states: none, preliminary (to sign), final, amended")
    ] = None,
    robot_id: OptionalId = None,
    patient_id: OptionalId = None,
    reviewer_id: OptionalId = None,
    q: Annotated[str | None, Query(max_length=64, description="part of the MRN or a name")] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Worklist:
    """Newest first. Unknown filters and malformed dates are refused (422) with what is allowed."""
    where = WorklistFilter(
        since=since,
        until=until,
        states=tuple(state or ()),
        review=tuple(review or ()),
        robot_id=robot_id,
        patient_id=patient_id,
        reviewer_id=reviewer_id,
        q=q.strip() if q else None,
    )
    return worklist.list_worklist(db, by, where, limit=limit, offset=offset)
