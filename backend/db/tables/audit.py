from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import ForeignKey, Index, String
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, JsonDoc, utcnow


class AuditEvent(Base):
    """Who did what to which record, and when. Reads of patient data are recorded too."""

    __tablename__ = "audit_events"
    __table_args__ = (Index("ix_audit_events_resource", "resource", "resource_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(default=utcnow, index=True)
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    username: Mapped[str] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(32))
    resource: Mapped[str] = mapped_column(String(32))
    resource_id: Mapped[str | None] = mapped_column(String(64))
    detail: Mapped[dict[str, Any]] = mapped_column(JsonDoc, default=dict)
    # "ok", or "refused": the request was turned down (a 403, a failed sign-in, a refused sign-off...) and
    # changed nothing. Its own column so the audit page can filter on it.
    outcome: Mapped[str] = mapped_column(String(16), default="ok", server_default="ok", index=True)
