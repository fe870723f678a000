from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import String, Text
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, JsonDoc, OptionalJsonDoc, utcnow
from backend.db.tables.enums import RobotKind, db_enum


class Robot(Base):
    """An arm the console can drive: the PyBullet simulation or a real xArm 6 at ``address``.

    ``stop_*`` is the latched stop: set when a started scan ends aborted (in the same transaction as the scan's
    end), cleared only by a person's acknowledgement. While it is set no scan or teach session starts on the
    robot. ``stop_scan_id`` names the scan that ended so (no foreign key: scans already reference robots).

    ``slicer_stream`` is the robot's 3D Slicer stream setting (``SlicerStreamSettings``, the fields of
    ``controller.interop.slicer_stream.SlicerStreamConfig``); NULL until it is first set, and off unless its
    ``enabled`` is true.
    """

    __tablename__ = "robots"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    kind: Mapped[RobotKind] = mapped_column(db_enum(RobotKind, "robot_kind"))
    address: Mapped[str | None] = mapped_column(String(255))
    calibration: Mapped[dict[str, Any]] = mapped_column(JsonDoc, default=dict)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    stop_latched_at: Mapped[dt.datetime | None]
    stop_reason: Mapped[str | None] = mapped_column(Text)
    stop_scan_id: Mapped[int | None]
    slicer_stream: Mapped[dict[str, Any] | None] = mapped_column(OptionalJsonDoc)
