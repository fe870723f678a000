from __future__ import annotations

import datetime as dt

from sqlalchemy import ForeignKey, Index, String, UniqueConstraint, text
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow
from backend.db.tables.enums import SessionState, SubjectKind, db_enum


class DemonstrationSession(Base):
    """A technician teaching a robot (in teach mode) on a phantom or a patient; at most one recording per robot."""

    __tablename__ = "demonstration_sessions"
    __table_args__ = (
        Index(
            "uq_demonstration_sessions_recording_robot",
            "robot_id",
            unique=True,
            sqlite_where=text("state = 'recording'"),
            postgresql_where=text("state = 'recording'"),
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id", ondelete="RESTRICT"), index=True)
    technician_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    subject_kind: Mapped[SubjectKind] = mapped_column(db_enum(SubjectKind, "subject_kind"))
    phantom_name: Mapped[str | None] = mapped_column(String(128))
    patient_id: Mapped[int | None] = mapped_column(ForeignKey("patients.id", ondelete="RESTRICT"))
    state: Mapped[SessionState] = mapped_column(db_enum(SessionState, "session_state"))
    notes: Mapped[str] = mapped_column(String(1000), default="")
    started_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    stopped_at: Mapped[dt.datetime | None]


class Demonstration(Base):
    """One recorded demonstration: a file in the recorder's format in the artifact store."""

    __tablename__ = "demonstrations"
    __table_args__ = (UniqueConstraint("session_id", "seq", name="uq_demonstrations_session_seq"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("demonstration_sessions.id", ondelete="RESTRICT"), index=True)
    seq: Mapped[int]
    format: Mapped[str] = mapped_column(String(64))
    artifact_path: Mapped[str] = mapped_column(String(500))
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int]
    samples: Mapped[int]
    duration_s: Mapped[float]
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
