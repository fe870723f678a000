"""A robot's calibrations as numbered versions: each submission adds one, none is changed or deleted.

The newest version of each kind is also copied into ``robots.calibration[kind]``, which is what the worker is given;
this table is the history behind it (who submitted which document, when). Deleting a robot (allowed only while it
has no scans or teach sessions) deletes its history with it: a calibration means nothing without its arm.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import CheckConstraint, ForeignKey, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, JsonDoc, utcnow
from backend.db.tables.enums import CalibrationKind, db_enum


class RobotCalibration(Base):
    __tablename__ = "robot_calibrations"
    __table_args__ = (
        UniqueConstraint("robot_id", "kind", "version", name="uq_robot_calibrations_robot_kind_version"),
        CheckConstraint("version >= 1", name="version_positive"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"), index=True)
    kind: Mapped[CalibrationKind] = mapped_column(db_enum(CalibrationKind, "calibration_kind"))
    version: Mapped[int]
    document: Mapped[dict[str, Any]] = mapped_column(JsonDoc)  # the sonospine.calibration/1 document as stored
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))


__all__ = ["RobotCalibration"]
