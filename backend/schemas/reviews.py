"""Review and sign-off of a scan's report: the requests, a version as published, and the report's review state."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import AfterValidator, StringConstraints

from backend.db.tables import ReviewStatus
from backend.schemas.common import PublicSchema, Schema, _printable

Conclusion = Annotated[str, StringConstraints(strip_whitespace=True, max_length=4000), AfterValidator(_printable)]
MIN_REASON_CHARS = 3


def _reason_given(value: str) -> str:
    if len(value) < MIN_REASON_CHARS:
        raise ValueError(
            f"an amendment needs its reason (at least {MIN_REASON_CHARS} characters): which finding changed and why"
        )
    return value


Reason = Annotated[
    str,
    StringConstraints(strip_whitespace=True, max_length=1000),
    AfterValidator(_printable),
    AfterValidator(_reason_given),
]


class ReviewSign(Schema):
    """A clinician signs the report as it stands: the preliminary report becomes version 1, ``final``."""

    conclusion: Conclusion = ""


class ReviewAmend(Schema):
    """A clinician amends a signed report: a new version (``amended``) with its reason; the old one is kept."""

    conclusion: Conclusion
    reason: Reason


class ReportVersionPublic(PublicSchema):
    version: int
    status: ReviewStatus
    conclusion: str
    amendment_reason: str | None
    report_sha256: str
    signed_by_id: int
    signed_by: str  # user name
    signed_by_name: str  # full name
    signed_at: dt.datetime


class ReviewPublic(PublicSchema):
    """Where a scan's report stands: ``preliminary`` until a clinician signs it, then ``final``, then ``amended``."""

    scan_id: int
    status: ReviewStatus
    signable: bool  # whether a sign-off (or, once signed, an amendment) can be made now
    why_not: str | None  # when not signable: why
    current: ReportVersionPublic | None
    versions: list[ReportVersionPublic]  # every version, newest first; none is ever changed or deleted
