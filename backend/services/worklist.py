"""The worklist: scans of a period (today, the last days) with their patient, robot, operator and review state.

One query: scans joined to their patient, robot and creator, and to the newest version of their report (if any)
and its signer. Filters combine with AND; ``q`` matches part of the MRN or a name. Newest first.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, func, or_, select
from sqlalchemy.orm import Session, aliased

from backend.db.tables import (
    FINAL_SCAN_STATES,
    Patient,
    ReviewStatus,
    Robot,
    Scan,
    ScanState,
    User,
)
from backend.errors import InvalidInput
from backend.schemas.worklist import Worklist, WorklistItem, WorklistPatient, WorklistReview, WorklistRobot
from backend.services import audit, reviews

MAX_PERIOD = dt.timedelta(days=366)


@dataclass(frozen=True)
class WorklistFilter:
    since: dt.datetime | None = None  # scans created at or after (inclusive)
    until: dt.datetime | None = None  # ... and before (exclusive)
    states: tuple[ScanState, ...] = ()
    review: tuple[ReviewStatus, ...] = ()
    robot_id: int | None = None
    patient_id: int | None = None
    reviewer_id: int | None = None
    q: str | None = None

    def check(self) -> None:
        if self.since is not None and self.until is not None:
            if self.until <= self.since:
                raise InvalidInput(
                    "until",
                    self.until.isoformat(),
                    f"the period must end after it starts (since={self.since.isoformat()})",
                )
            if self.until - self.since > MAX_PERIOD:
                raise InvalidInput(
                    "until", self.until.isoformat(), f"a worklist covers at most {MAX_PERIOD.days} days; narrow it"
                )


def _review_condition(current, statuses: tuple[ReviewStatus, ...]):  # type: ignore[no-untyped-def]
    parts = []
    ended_with_report = and_(Scan.state.in_(FINAL_SCAN_STATES), Scan.report.is_not(None))
    for status in statuses:
        if status == ReviewStatus.none:
            parts.append(and_(current.id.is_(None), ~ended_with_report))
        elif status == ReviewStatus.preliminary:
            parts.append(and_(current.id.is_(None), ended_with_report))
        else:
            parts.append(current.status == status)
    return or_(*parts)


def list_worklist(db: Session, by: User, where: WorklistFilter, *, limit: int, offset: int) -> Worklist:
    where.check()
    current = reviews.current_versions()
    operator, reviewer = aliased(User), aliased(User)
    ended_with_report = and_(Scan.state.in_(FINAL_SCAN_STATES), Scan.report.is_not(None))
    columns = (
        Scan.id,
        Scan.state,
        Scan.job,
        Scan.created_at,
        Scan.started_at,
        Scan.ended_at,
        Scan.abort_reason,
        Scan.max_cobb_estimate_deg,
        Patient.id,
        Patient.mrn,
        Patient.family_name,
        Patient.given_name,
        Robot.id,
        Robot.name,
        operator.username,
        current.status,
        current.version,
        reviewer.username,
        reviewer.full_name,
        current.signed_at,
        ended_with_report,
    )
    query = (
        select(*columns)
        .join(Patient, Patient.id == Scan.patient_id)
        .join(Robot, Robot.id == Scan.robot_id)
        .join(operator, operator.id == Scan.created_by_id)
        .outerjoin(current, current.scan_id == Scan.id)
        .outerjoin(reviewer, reviewer.id == current.signed_by_id)
    )
    filters = []
    if where.since is not None:
        filters.append(Scan.created_at >= where.since)
    if where.until is not None:
        filters.append(Scan.created_at < where.until)
    if where.states:
        filters.append(Scan.state.in_(where.states))
    if where.review:
        filters.append(_review_condition(current, where.review))
    if where.robot_id is not None:
        filters.append(Scan.robot_id == where.robot_id)
    if where.patient_id is not None:
        filters.append(Scan.patient_id == where.patient_id)
    if where.reviewer_id is not None:
        filters.append(current.signed_by_id == where.reviewer_id)
    if where.q:
        pattern = f"%{where.q.lower()}%"
        filters.append(
            or_(
                func.lower(Patient.mrn).like(pattern),
                func.lower(Patient.family_name).like(pattern),
                func.lower(Patient.given_name).like(pattern),
            )
        )
    query = query.where(*filters)
    total = db.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = db.execute(query.order_by(Scan.created_at.desc(), Scan.id.desc()).limit(limit).offset(offset)).all()
    items = [_item(row) for row in rows]
    audit.record_read(
        db, by, "worklist", None, returned=[i.scan_id for i in items], patients=sorted({i.patient.id for i in items})
    )
    return Worklist(items=items, total=total, limit=limit, offset=offset, since=where.since, until=where.until)


def _item(row: Any) -> WorklistItem:
    (scan_id, state, job, created, started, ended, reason, cobb, pid, mrn, family, given, rid, rname, op,
     status, version, reviewer, reviewer_name, signed_at, ended_with_report) = row  # fmt: skip
    if status is None:
        status = ReviewStatus.preliminary if ended_with_report else ReviewStatus.none
    return WorklistItem(
        scan_id=scan_id,
        state=state,
        job=job,
        created_at=created,
        started_at=started,
        ended_at=ended,
        abort_reason=reason,
        max_cobb_estimate_deg=cobb,
        patient=WorklistPatient(id=pid, mrn=mrn, family_name=family, given_name=given),
        robot=WorklistRobot(id=rid, name=rname),
        operator=op,
        review=WorklistReview(
            status=ReviewStatus(status),
            version=version,
            reviewer=reviewer,
            reviewer_name=reviewer_name,
            signed_at=signed_at,
        ),
    )
