from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import ForeignKey, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, JsonDoc, utcnow
from backend.db.tables.enums import GainModelState, db_enum


class GainModel(Base):
    """Impedance gains fitted from chosen demonstrations of one session; usable by scans once approved."""

    __tablename__ = "gain_models"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(128))
    session_id: Mapped[int | None] = mapped_column(ForeignKey("demonstration_sessions.id", ondelete="RESTRICT"))
    demonstration_ids: Mapped[list[int]] = mapped_column(JsonDoc, default=list)
    components: Mapped[int]
    state: Mapped[GainModelState] = mapped_column(db_enum(GainModelState, "gain_model_state"))
    progress: Mapped[float] = mapped_column(default=0.0)
    error: Mapped[str | None] = mapped_column(Text)
    gains_path: Mapped[str | None] = mapped_column(String(500))
    gains_sha256: Mapped[str | None] = mapped_column(String(64))
    statistics: Mapped[dict[str, Any]] = mapped_column(JsonDoc, default=dict)
    created_by_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    approved_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    approved_at: Mapped[dt.datetime | None]
