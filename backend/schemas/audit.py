from __future__ import annotations

import datetime as dt
from typing import Any

from backend.schemas.common import PublicSchema


class AuditEventPublic(PublicSchema):
    id: int
    at: dt.datetime
    user_id: int | None
    username: str
    action: str
    resource: str
    resource_id: str | None
    detail: dict[str, Any]
    outcome: str  # "ok" or "refused"
