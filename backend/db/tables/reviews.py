"""A clinician's sign-off of a scan's report, and each amendment after it, kept as numbered versions.

A scan's report is *preliminary* until a clinician signs it: then version 1 (``final``) exists. An amendment adds
version 2, 3, ... (``amended``) with its reason; older versions are never changed or deleted. The measurement a
version signed is named by the SHA-256 of the report JSON it was shown, so a later reader can tell what was signed.
"""

from __future__ import annotations

import datetime as dt
import enum

from sqlalchemy import CheckConstraint, ForeignKey, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow
from backend.db.tables.enums import db_enum


class ReviewStatus(enum.StrEnum):
    """The state of a scan's report for its readers (FHIR ``DiagnosticReport.status`` uses the same words)."""

    none = "none"  # nothing to review yet: the scan has not ended, or it ended without a report
    preliminary = "preliminary"  # ended with a report; no clinician has signed it
    final = "final"  # signed (version 1)
    amended = "amended"  # signed, then amended at least once (version ≥ 2)


SIGNED_STATUSES = (ReviewStatus.final, ReviewStatus.amended)


class ReportVersion(Base):
    __tablename__ = "report_versions"
    __table_args__ = (
        UniqueConstraint("scan_id", "version", name="uq_report_versions_scan_version"),
        CheckConstraint("version >= 1", name="version_positive"),
        CheckConstraint(
            "(version = 1 AND status = 'final' AND amendment_reason IS NULL) "
            "OR (version > 1 AND status = 'amended' AND amendment_reason IS NOT NULL)",
            name="amendment_has_reason",
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="RESTRICT"), index=True)
    version: Mapped[int]
    status: Mapped[ReviewStatus] = mapped_column(db_enum(ReviewStatus, "review_status"))
    conclusion: Mapped[str] = mapped_column(Text, default="")
    amendment_reason: Mapped[str | None] = mapped_column(Text)
    report_sha256: Mapped[str] = mapped_column(String(64))
    signed_by_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    signed_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


__all__ = ["SIGNED_STATUSES", "ReportVersion", "ReviewStatus"]
