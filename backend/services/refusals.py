"""Refused requests in the audit trail: who asked for what, and why it was turned down (nothing changed).

The app's error handlers call ``record`` for every 4xx answer except 401 (nobody is signed in: the sign-in's own
failures are audited as ``login_failed``) and 404 (a missing record is not a refusal). The entry goes through the
read-audit sink, in its own transaction: the request's transaction is rolled back, and its refusal must not be.
"""

from __future__ import annotations

import re
from typing import Any

from starlette.requests import Request

from backend.db.base import utcnow
from backend.db.tables import User
from backend.services.audit import REFUSED

NOT_REFUSALS = frozenset({401, 404})
_API_PATH = re.compile(r"^/api/v\d+/(?P<resource>[A-Za-z_-]+)(?:/(?P<id>[^/]+))?")
USER_KEY = "sonospine_user"  # where deps.get_user leaves the signed-in user on request.state
CLIENT_KEY = "sonospine_client"  # and where a machine client's id is left, for its refusals


def signed_in_user(request: Request) -> User | None:
    user = getattr(request.state, USER_KEY, None)
    return user if isinstance(user, User) else None


def entry(request: Request, user: User | None, status: int, code: str, reason: str) -> dict[str, Any]:
    """The audit row of one refused request (the columns of ``AuditEvent``)."""
    match = _API_PATH.match(request.url.path)
    resource = (match.group("resource") if match else "page")[:32]
    resource_id = match.group("id") if match else None
    detail: dict[str, Any] = {
        "method": request.method,
        "path": request.url.path[:300],
        "status": status,
        "code": code,
        "reason": reason[:500],
    }
    client_id = getattr(request.state, CLIENT_KEY, None)
    if client_id is not None:
        detail["client_id"] = client_id
    return {
        "at": utcnow(),
        "user_id": user.id if user is not None else None,
        "username": user.username if user is not None else "anonymous",
        "action": "refused",
        "resource": resource,
        "resource_id": resource_id[:64] if resource_id else None,
        "detail": detail,
        "outcome": REFUSED,
    }


def record(request: Request, status: int, code: str, reason: str) -> None:
    """Audit a refused request (see the module's rule for which ones); never raises."""
    if status in NOT_REFUSALS or not 400 <= status < 500:
        return
    state = getattr(request.app.state, "sonospine", None)
    if state is None:
        return
    user = signed_in_user(request)
    if user is None and status != 403:
        return  # an anonymous malformed request is noise, not someone turned away
    state.audit_sink.put(entry(request, user, status, code, reason))
