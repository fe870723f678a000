from __future__ import annotations

import datetime as dt

from sqlalchemy import CheckConstraint, String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow


class ForcePreset(Base):
    """A BMI range [bmi_min, bmi_max) and the pressing force a scan of such a patient uses.

    Ranges of different presets never overlap (checked by the service under a write lock).
    """

    __tablename__ = "force_presets"
    __table_args__ = (
        CheckConstraint("bmi_min < bmi_max", name="bmi_range_ordered"),
        CheckConstraint("target_force_n > 0", name="force_positive"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    bmi_min: Mapped[float]
    bmi_max: Mapped[float]
    target_force_n: Mapped[float]
    description: Mapped[str] = mapped_column(String(500), default="")
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)
