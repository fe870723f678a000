"""The clinic's worklist: one row per scan with its state, patient, robot, operator and review."""

from __future__ import annotations

import datetime as dt

from backend.db.tables import ReviewStatus, ScanState
from backend.schemas.common import PublicSchema


class WorklistPatient(PublicSchema):
    id: int
    mrn: str
    family_name: str
    given_name: str


class WorklistRobot(PublicSchema):
    id: int
    name: str


class WorklistReview(PublicSchema):
    status: ReviewStatus
    version: int | None  # the current signed version, when signed
    reviewer: str | None  # user name of whoever signed the current version
    reviewer_name: str | None
    signed_at: dt.datetime | None


class WorklistItem(PublicSchema):
    scan_id: int
    state: ScanState
    job: str
    created_at: dt.datetime
    started_at: dt.datetime | None
    ended_at: dt.datetime | None
    abort_reason: str | None
    max_cobb_estimate_deg: float | None
    patient: WorklistPatient
    robot: WorklistRobot
    operator: str  # user name of whoever created the scan
    review: WorklistReview


class Worklist(PublicSchema):
    items: list[WorklistItem]
    total: int
    limit: int
    offset: int
    since: dt.datetime | None
    until: dt.datetime | None
