"""DICOM instances a scan has been exported as, and the jobs that send them to the hospital's archive.

An instance's SOP Instance UID names one content: exporting the same content again gives the same UID, changed
content (a corrected patient name, a new measurement) a new instance that supersedes the old one
(``superseded_by_id``). An export job sends a scan's current instances; each instance is stored in the archive at
most once (``export_items``: unique per target and instance), so a retry never sends twice what was stored.
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import ForeignKey, Index, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow


class DicomInstance(Base):
    __tablename__ = "dicom_instances"
    __table_args__ = (Index("ix_dicom_instances_scan_kind", "scan_id", "kind"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))  # coronal | sweep | sr | rejection
    sop_class_uid: Mapped[str] = mapped_column(String(64))
    series_instance_uid: Mapped[str] = mapped_column(String(64))
    sop_instance_uid: Mapped[str] = mapped_column(String(64), unique=True)
    content_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    superseded_by_id: Mapped[int | None] = mapped_column(ForeignKey("dicom_instances.id", ondelete="SET NULL"))
    superseded_at: Mapped[dt.datetime | None]
    # a rejection note (IHE IOCM key object selection) names the stored instance it withdraws from the archive
    rejects_id: Mapped[int | None] = mapped_column(ForeignKey("dicom_instances.id", ondelete="SET NULL"))


class ExportJob(Base):
    """Sending a scan's instances to an archive; retried in the background until every instance is stored."""

    __tablename__ = "export_jobs"

    id: Mapped[int] = mapped_column(primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"), index=True)
    target: Mapped[str] = mapped_column(String(500))  # the archive's DICOMweb base URL
    state: Mapped[str] = mapped_column(String(16), index=True)  # pending | sending | sent | failed
    attempts: Mapped[int] = mapped_column(default=0)
    next_attempt_at: Mapped[dt.datetime | None]
    last_error: Mapped[str | None] = mapped_column(Text)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)
    sent_at: Mapped[dt.datetime | None]


class ExportItem(Base):
    """One instance stored in one archive (written only after the archive confirmed it)."""

    __tablename__ = "export_items"
    __table_args__ = (UniqueConstraint("target", "instance_id", name="uq_export_items_target_instance"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("export_jobs.id", ondelete="CASCADE"), index=True)
    instance_id: Mapped[int] = mapped_column(ForeignKey("dicom_instances.id", ondelete="CASCADE"))
    target: Mapped[str] = mapped_column(String(500))
    stored_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


__all__ = ["DicomInstance", "ExportItem", "ExportJob"]
