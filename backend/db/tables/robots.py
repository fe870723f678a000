from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, JsonDoc, utcnow
from backend.db.tables.enums import RobotKind, db_enum


class Robot(Base):
    """An arm the console can drive: the PyBullet simulation or a real xArm 6 at ``address``."""

    __tablename__ = "robots"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    kind: Mapped[RobotKind] = mapped_column(db_enum(RobotKind, "robot_kind"))
    address: Mapped[str | None] = mapped_column(String(255))
    calibration: Mapped[dict[str, Any]] = mapped_column(JsonDoc, default=dict)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
