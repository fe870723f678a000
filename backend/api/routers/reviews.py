"""Review and sign-off of a scan's report (``/scans/{id}/review``)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends

from backend.api.deps import CurrentUser, IdPath, ReportReader, SessionDep
from backend.db.tables import User
from backend.schemas.reviews import ReviewAmend, ReviewPublic, ReviewSign
from backend.services import reviews

router = APIRouter(prefix="/scans", tags=["reviews"])


async def _signer(user: CurrentUser) -> User:
    """The role rule before anything else (a body is not even read for a role that may not sign)."""
    reviews.check_signer(user)
    return user


Signer = Annotated[User, Depends(_signer)]


@router.get("/{scan_id}/review", response_model=ReviewPublic)
def get_review(scan_id: IdPath, db: SessionDep, by: ReportReader) -> ReviewPublic:
    """The report's review state (``preliminary`` until a clinician signs it) and every signed version."""
    return reviews.get(db, scan_id, by)


@router.post("/{scan_id}/review/sign", response_model=ReviewPublic)
def sign_report(scan_id: IdPath, body: ReviewSign, db: SessionDep, by: Signer) -> ReviewPublic:
    """A clinician signs the ended scan's report: it becomes version 1, ``final``. Other roles get 403."""
    return reviews.sign(db, scan_id, body, by)


@router.post("/{scan_id}/review/amend", response_model=ReviewPublic)
def amend_report(scan_id: IdPath, body: ReviewAmend, db: SessionDep, by: Signer) -> ReviewPublic:
    """A clinician amends the signed report with a reason: a new version (``amended``); the older ones are kept."""
    return reviews.amend(db, scan_id, body, by)
