"""Every error becomes JSON a person can act on: ``{"detail": "...", "code": "..."}`` (plus ``errors`` for 422).

On a WebSocket the same errors close the socket with a code of its own: 4000 + the HTTP status (4401 not signed
in, 4403 role, 4404 unknown record, 4422 bad parameter, 4429 throttled) and the message as the close reason. The
socket is accepted first so that the code reaches the browser (a refusal before the handshake completes arrives
as a bare HTTP 403, whatever the reason).

Validation errors never repeat a password, secret or token. Every refused request (a 4xx other than 401 and 404)
is audited by ``backend.services.refusals``.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError, WebSocketRequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocket, WebSocketState

from backend.errors import BackendError
from backend.services import refusals

log = logging.getLogger(__name__)

# Constraint names (see backend.db.base.NAMING_CONVENTION) → what the person should know.
_CONSTRAINTS = {
    "uq_patients_mrn": "a patient with this MRN already exists",
    "uq_users_username": "this user name is taken",
    "uq_force_presets_name": "a preset with this name already exists",
    "uq_robots_name": "a robot with this name already exists",
    "uq_scans_active_robot": "the robot is already running a scan; wait for it to end or stop it",
    "uq_demonstration_sessions_recording_robot": "the robot is already recording a teach session",
}


def _location(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc if p not in ("body",)) or "body"


# Fields whose values are never shown in a message or a log (the value itself is the secret).
SECRET_FIELDS = ("password", "secret", "token", "ticket")


def _is_secret(loc: tuple[Any, ...]) -> bool:
    return any(isinstance(p, str) and any(word in p.lower() for word in SECRET_FIELDS) for p in loc)


def _validation_message(errors: list[dict[str, Any]]) -> str:
    parts = []
    for error in errors[:5]:
        message = str(error.get("msg", "invalid")).removeprefix("Value error, ")
        value = error.get("input")
        loc = tuple(error.get("loc", ()))
        hidden = isinstance(value, dict | list) or value is None or _is_secret(loc)
        shown = "" if hidden else f" (got {str(value)[:60]!r})"
        parts.append(f"{_location(tuple(error.get('loc', ())))}: {message}{shown}")
    more = f"; and {len(errors) - 5} more" if len(errors) > 5 else ""
    return "; ".join(parts) + more


def ws_close_code(status_code: int) -> int:
    return 4000 + status_code if 400 <= status_code < 500 else 1011


async def close_websocket(websocket: WebSocket, status_code: int, message: str) -> None:
    """Refuse a WebSocket with its close code (accepting it first, so the code is what the client sees)."""
    if websocket.application_state == WebSocketState.CONNECTING:
        await websocket.accept()
    if websocket.application_state != WebSocketState.DISCONNECTED:
        reason = message.encode()[:120].decode(errors="ignore")  # a close reason is at most 123 bytes
        await websocket.close(code=ws_close_code(status_code), reason=reason)


def install(app: FastAPI) -> None:
    @app.exception_handler(BackendError)
    async def backend_error(connection: HTTPConnection, exc: BackendError) -> JSONResponse | None:
        if isinstance(connection, WebSocket):
            await close_websocket(connection, exc.status_code, exc.message)
            return None
        refusals.record(connection, exc.status_code, exc.code, exc.message)  # type: ignore[arg-type]
        return JSONResponse({"detail": exc.message, "code": exc.code}, status_code=exc.status_code, headers=exc.headers)

    @app.exception_handler(WebSocketRequestValidationError)
    async def websocket_validation_error(websocket: WebSocket, exc: WebSocketRequestValidationError) -> None:
        await close_websocket(websocket, 422, _validation_message(list(exc.errors())))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": str(e.get("type", ""))}
            for e in exc.errors()
        ]
        message = _validation_message(list(exc.errors()))
        refusals.record(request, 422, "invalid_input", message)
        return JSONResponse({"detail": message, "code": "invalid_input", "errors": errors}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 400 and "parsing the body" in detail:
            detail = "the request body is not valid JSON (or not in the declared content type)"
        return JSONResponse(
            {"detail": detail, "code": f"http_{exc.status_code}"}, status_code=exc.status_code, headers=exc.headers
        )

    @app.exception_handler(IntegrityError)
    async def integrity_error(request: Request, exc: IntegrityError) -> JSONResponse:
        text = str(exc.orig)
        detail = next((msg for name, msg in _CONSTRAINTS.items() if name in text), None)
        if detail is None:
            log.warning("integrity error: %s", text)
            detail = "the change conflicts with existing records (a referenced record is missing or in use)"
        refusals.record(request, 409, "conflict", detail)
        return JSONResponse({"detail": detail, "code": "conflict"}, status_code=409)

    @app.exception_handler(OperationalError)
    async def operational_error(_request: Request, exc: OperationalError) -> JSONResponse:
        log.error("database unavailable: %s", exc.orig)
        return JSONResponse(
            {"detail": "the database is busy or unavailable; try again in a moment", "code": "unavailable"},
            status_code=503,
        )
