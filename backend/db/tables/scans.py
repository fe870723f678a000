from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import CheckConstraint, ForeignKey, Index, String, Text, UniqueConstraint, text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db.base import Base, JsonDoc, utcnow
from backend.db.tables.enums import ForceSource, ScanEventKind, ScanState, db_enum

# One active scan per robot, enforced by the database itself (a partial unique index), not only by the service.
_ACTIVE = text("state IN ('running', 'stopping')")


class Scan(Base):
    __tablename__ = "scans"
    __table_args__ = (
        CheckConstraint("target_force_n > 0", name="force_positive"),
        Index("uq_scans_active_robot", "robot_id", unique=True, sqlite_where=_ACTIVE, postgresql_where=_ACTIVE),
        Index("ix_scans_patient_created", "patient_id", "created_at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="RESTRICT"))
    preset_id: Mapped[int | None] = mapped_column(ForeignKey("force_presets.id", ondelete="RESTRICT"))
    target_force_n: Mapped[float]
    force_source: Mapped[ForceSource] = mapped_column(db_enum(ForceSource, "force_source"))
    gain_model_id: Mapped[int | None] = mapped_column(ForeignKey("gain_models.id", ondelete="RESTRICT"))
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id", ondelete="RESTRICT"), index=True)
    job: Mapped[str] = mapped_column(String(32))
    state: Mapped[ScanState] = mapped_column(db_enum(ScanState, "scan_state"), index=True)
    abort_reason: Mapped[str | None] = mapped_column(Text)
    report: Mapped[dict[str, Any] | None] = mapped_column(JsonDoc, deferred=True)
    max_cobb_estimate_deg: Mapped[float | None]  # copied from the report, for lists and trends
    created_by_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None]
    ended_at: Mapped[dt.datetime | None]
    # The hospital's order, when the scan was started from a worklist entry (DICOM Modality Worklist); the study
    # UID is the worklist's, else made at the first DICOM export and kept.
    accession_number: Mapped[str | None] = mapped_column(String(16))
    requested_procedure_id: Mapped[str | None] = mapped_column(String(16))
    study_instance_uid: Mapped[str | None] = mapped_column(String(64))

    events: Mapped[list[ScanEvent]] = relationship(order_by="ScanEvent.id", lazy="raise", viewonly=True)
    artifacts: Mapped[list[ScanArtifact]] = relationship(order_by="ScanArtifact.id", lazy="raise", viewonly=True)


class ScanEvent(Base):
    """The scan's history: state transitions, commands, safety events and errors, in order."""

    __tablename__ = "scan_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"), index=True)
    at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    kind: Mapped[ScanEventKind] = mapped_column(db_enum(ScanEventKind, "scan_event_kind"))
    state: Mapped[str | None] = mapped_column(String(32))
    time_s: Mapped[float | None]  # on the job's clock, when the worker reported it
    message: Mapped[str] = mapped_column(Text, default="")
    data: Mapped[dict[str, Any]] = mapped_column(JsonDoc, default=dict)


class ScanArtifact(Base):
    """A finished file in the artifact store; the row is committed only after the file is complete on disk."""

    __tablename__ = "scan_artifacts"
    __table_args__ = (UniqueConstraint("scan_id", "name", name="uq_scan_artifacts_scan_name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(128))
    relpath: Mapped[str] = mapped_column(String(500))
    media_type: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int]
    sha256: Mapped[str] = mapped_column(String(64))
    complete: Mapped[bool] = mapped_column(default=True)  # False: kept from a worker that died mid-scan
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


__all__ = ["Scan", "ScanArtifact", "ScanEvent"]
