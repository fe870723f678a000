from __future__ import annotations

import datetime as dt

from sqlalchemy import CheckConstraint, String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, utcnow
from backend.db.tables.enums import Sex, db_enum


class Patient(Base):
    """Demographics; the BMI is derived from height and weight, never stored or typed in."""

    __tablename__ = "patients"
    __table_args__ = (
        CheckConstraint("height_cm > 0", name="height_positive"),
        CheckConstraint("weight_kg > 0", name="weight_positive"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    mrn: Mapped[str] = mapped_column(String(64), unique=True)
    family_name: Mapped[str] = mapped_column(String(128))
    given_name: Mapped[str] = mapped_column(String(128))
    birth_date: Mapped[dt.date]
    sex: Mapped[Sex] = mapped_column(db_enum(Sex, "sex"))
    height_cm: Mapped[float]
    weight_kg: Mapped[float]
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)

    @property
    def bmi(self) -> float:
        """[kg/m²]"""
        return self.weight_kg / (self.height_cm / 100.0) ** 2
