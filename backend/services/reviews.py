"""Review and sign-off: a scan's report is *preliminary* until a clinician signs it; amendments add versions.

Rules:
- only a clinician signs or amends (admins run the console, they do not read scans);
- a report can be signed once the scan has ended with a report; signing twice is refused (amend instead);
- an amendment needs a signed report and a reason; it becomes the next version, older ones stay as they were;
- each version records the SHA-256 of the report JSON it signed.

``verification`` is the small read the DICOM SR export uses for its VerificationFlag and verifying observer.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, aliased

from backend.db.tables import FINAL_SCAN_STATES, ReportVersion, ReviewStatus, Role, Scan, User
from backend.errors import Conflict, Forbidden
from backend.schemas.reviews import ReportVersionPublic, ReviewAmend, ReviewPublic, ReviewSign
from backend.services import audit, scans

SIGNING_ROLES = (Role.clinician,)


@dataclass(frozen=True)
class Verification:
    """The current signed version of a scan's report, as an export states it (DICOM SR: VERIFIED + observer)."""

    status: ReviewStatus  # final | amended
    version: int
    signed_by_username: str
    signed_by_name: str
    signed_at: dt.datetime
    amendment_reason: str | None
    conclusion: str


def current_versions() -> Any:
    """``ReportVersion`` aliased to each scan's newest version (outer-join it on ``scan_id``)."""
    newest = (
        select(ReportVersion.scan_id, func.max(ReportVersion.version).label("version"))
        .group_by(ReportVersion.scan_id)
        .subquery("newest")
    )
    return aliased(
        ReportVersion,
        select(ReportVersion)
        .join(newest, and_(newest.c.scan_id == ReportVersion.scan_id, newest.c.version == ReportVersion.version))
        .subquery("current_version"),
    )


def report_sha256(report: dict[str, Any] | None) -> str:
    """Hash of the report as stored (canonical JSON: sorted keys, no spaces)."""
    text = json.dumps(report, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _versions(db: Session, scan_id: int) -> list[tuple[ReportVersion, User]]:
    rows = db.execute(
        select(ReportVersion, User)
        .join(User, User.id == ReportVersion.signed_by_id)
        .where(ReportVersion.scan_id == scan_id)
        .order_by(ReportVersion.version.desc())
    ).all()
    return [(version, user) for version, user in rows]


def _public(version: ReportVersion, user: User) -> ReportVersionPublic:
    return ReportVersionPublic(
        version=version.version,
        status=version.status,
        conclusion=version.conclusion,
        amendment_reason=version.amendment_reason,
        report_sha256=version.report_sha256,
        signed_by_id=user.id,
        signed_by=user.username,
        signed_by_name=user.full_name,
        signed_at=version.signed_at,
    )


def why_not_signable(scan: Scan) -> str | None:
    if scan.state not in FINAL_SCAN_STATES:
        return f"scan {scan.id} is {scan.state.value}; its report can be signed once the scan has ended"
    if scan.report is None:
        return f"scan {scan.id} ended without a report; there is nothing to sign"
    return None


def status_of(scan: Scan, latest: ReportVersion | None) -> ReviewStatus:
    if latest is not None:
        return latest.status
    return ReviewStatus.none if why_not_signable(scan) else ReviewStatus.preliminary


def review(db: Session, scan_id: int) -> ReviewPublic:
    scan = scans.load(db, scan_id, with_details=True)
    versions = _versions(db, scan_id)
    latest = versions[0][0] if versions else None
    why_not = why_not_signable(scan)
    return ReviewPublic(
        scan_id=scan_id,
        status=status_of(scan, latest),
        signable=why_not is None,
        why_not=why_not,
        current=_public(*versions[0]) if versions else None,
        versions=[_public(v, u) for v, u in versions],
    )


def get(db: Session, scan_id: int, by: User) -> ReviewPublic:
    result = review(db, scan_id)
    audit.record_read(db, by, "scan_review", scan_id)
    return result


def verification(db: Session, scan_id: int) -> Verification | None:
    """The signed state of the scan's report for an export, or None while it is preliminary."""
    versions = _versions(db, scan_id)
    if not versions:
        return None
    version, user = versions[0]
    return Verification(
        status=version.status,
        version=version.version,
        signed_by_username=user.username,
        signed_by_name=user.full_name or user.username,
        signed_at=version.signed_at,
        amendment_reason=version.amendment_reason,
        conclusion=version.conclusion,
    )


def check_signer(by: User) -> None:
    if by.role not in SIGNING_ROLES:
        allowed = ", ".join(r.value for r in SIGNING_ROLES)
        raise Forbidden(
            f"role {by.role.value!r} may not sign or amend reports; allowed roles: {allowed} (a clinician signs)"
        )


def _add_version(db: Session, scan: Scan, by: User, version: ReportVersion, action: str) -> ReviewPublic:
    db.add(version)
    detail = {"version": version.version, "status": version.status.value, "report_sha256": version.report_sha256}
    if version.amendment_reason:
        detail["reason"] = version.amendment_reason
    audit.record(db, by, action, "scan_review", scan.id, detail)
    try:
        db.commit()
    except IntegrityError as e:  # another clinician signed (or amended) in the same moment
        db.rollback()
        raise Conflict(
            f"scan {scan.id}'s report changed while you were signing (version {version.version} exists now); "
            "reload it and review the current version"
        ) from e
    return review(db, scan.id)


def _next_version(db: Session, scan_id: int) -> int:
    return (
        int(
            db.scalar(select(func.coalesce(func.max(ReportVersion.version), 0)).where(ReportVersion.scan_id == scan_id))
            or 0
        )
        + 1
    )


def sign(db: Session, scan_id: int, body: ReviewSign, by: User) -> ReviewPublic:
    check_signer(by)
    scan = scans.load(db, scan_id, with_details=True)
    why_not = why_not_signable(scan)
    if why_not:
        raise Conflict(why_not)
    number = _next_version(db, scan_id)
    if number > 1:
        raise Conflict(
            f"scan {scan_id}'s report is already signed (version {number - 1}); to change it, amend it with a reason"
        )
    version = ReportVersion(
        scan_id=scan_id,
        version=1,
        status=ReviewStatus.final,
        conclusion=body.conclusion,
        report_sha256=report_sha256(scan.report),
        signed_by_id=by.id,
    )
    return _add_version(db, scan, by, version, "sign")


def amend(db: Session, scan_id: int, body: ReviewAmend, by: User) -> ReviewPublic:
    check_signer(by)
    scan = scans.load(db, scan_id, with_details=True)
    number = _next_version(db, scan_id)
    if number == 1:
        raise Conflict(f"scan {scan_id}'s report is preliminary (not signed yet); sign it first, then amend it")
    version = ReportVersion(
        scan_id=scan_id,
        version=number,
        status=ReviewStatus.amended,
        conclusion=body.conclusion,
        amendment_reason=body.reason,
        report_sha256=report_sha256(scan.report),
        signed_by_id=by.id,
    )
    return _add_version(db, scan, by, version, "amend")
