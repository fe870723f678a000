"""The browser console on the API's own origin: page routes, static files, and the embedded 3D scene.

The console is plain files in ``frontend/static`` (no build step) that talk to ``/api/v1`` like any other client.
Every console path (``/patients/7``, ``/scans/3/live``, ...) returns the same page shell; its script picks the page.

The 3D scene is a viser server on a private loopback port, started by ``frontend.scene`` the first time a browser
opens ``/scene/`` (so the API's own tests never start one). The browser reaches it through ``/scene/ws``, a
same-origin WebSocket relay that checks the user's token first; the viser port itself is never exposed.

Imports point backend ← frontend: this module finds the console's files by path and imports the scene's code only
inside the request that needs it.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import importlib.util
import logging
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any, Protocol

from fastapi import APIRouter, FastAPI, Request, WebSocket
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool
from starlette.websockets import WebSocketDisconnect

from backend.api.state import AppState
from backend.db.tables import Role, User
from backend.errors import BackendError, Forbidden, Unauthorized
from backend.security import read_token

log = logging.getLogger(__name__)

# Paths the console's client-side router knows (frontend/static/js/routes.js); each returns the page shell.
PAGE_PATHS = (
    "/",
    "/setup",
    "/login",
    "/patients",
    "/patients/{rest:path}",
    "/scans/{rest:path}",
    "/robots",
    "/presets",
    "/demonstrations",
    "/demonstrations/{rest:path}",
    "/gain-models/{rest:path}",
    "/users",
)
SCENE_ROLES = (Role.admin, Role.clinician, Role.technician)
SCENE_MODULE = "frontend.scene"


def console_dir() -> Path | None:
    """``frontend/static`` of the installed ``frontend`` package, or None when the console is not installed."""
    spec = importlib.util.find_spec("frontend")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "static"
    return path if (path / "index.html").is_file() else None


class SceneService(Protocol):
    """What ``frontend.scene.start_scene`` returns."""

    port: int

    def client_html(self) -> str: ...

    def close(self) -> None: ...


class _SceneSlot:
    """The scene service of one app, started at most once (lazily)."""

    def __init__(self) -> None:
        self.service: SceneService | None = None
        self._lock = asyncio.Lock()

    async def get(self, app: FastAPI) -> SceneService:
        async with self._lock:
            if self.service is None:
                module: Any = importlib.import_module(SCENE_MODULE)
                state: AppState = app.state.sonospine
                self.service = await module.start_scene(state, asyncio.get_running_loop())
            return self.service

    def close(self) -> None:
        if self.service is not None:
            self.service.close()
            self.service = None


def _slot(app: Any) -> _SceneSlot:
    slot: _SceneSlot = app.state.console_scene
    return slot


def _authorize_scene(app: AppState, token: str | None) -> None:
    if not token:
        raise Unauthorized("sign in first: pass ?token=<access token>")
    claims = read_token(token, app.signing_key)
    with app.sessions() as db:
        user = db.get(User, claims.user_id)
        if user is None or not user.is_active:
            raise Unauthorized("this account no longer exists or is deactivated")
        if user.role not in SCENE_ROLES:
            allowed = ", ".join(r.value for r in SCENE_ROLES)
            raise Forbidden(f"role {user.role.value!r} may not watch the robot's scene; allowed roles: {allowed}")


async def _relay_scene(websocket: WebSocket, port: int) -> None:
    """Copy frames both ways between the browser and the local viser server until either side closes."""
    import websockets

    protocols = list(websocket.scope.get("subprotocols") or [])
    async with websockets.connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=protocols or None,
        max_size=None,
        open_timeout=10,  # type: ignore[arg-type]
    ) as upstream:
        await websocket.accept(subprotocol=upstream.subprotocol)

        async def down() -> None:
            async for message in upstream:
                if isinstance(message, bytes):
                    await websocket.send_bytes(message)
                else:
                    await websocket.send_text(message)

        async def up() -> None:
            while True:
                message = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    return
                if message.get("bytes") is not None:
                    await upstream.send(message["bytes"])
                elif message.get("text") is not None:
                    await upstream.send(message["text"])

        tasks = [asyncio.create_task(down()), asyncio.create_task(up())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task


def _router(static: Path) -> APIRouter:
    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        try:
            yield
        finally:
            await asyncio.to_thread(_slot(app).close)

    router = APIRouter(include_in_schema=False, lifespan=lifespan)
    shell = static / "index.html"

    async def page(request: Request) -> FileResponse:
        return FileResponse(shell, media_type="text/html", headers={"Cache-Control": "no-cache"})

    for path in PAGE_PATHS:
        router.add_api_route(path, page, methods=["GET"], response_class=FileResponse)

    @router.get("/scene/", response_class=HTMLResponse)
    async def scene_client(request: Request) -> Response:
        """viser's own browser client (one self-contained page), served from this origin."""
        service = await _slot(request.app).get(request.app)
        return HTMLResponse(service.client_html(), headers={"Cache-Control": "no-cache"})

    @router.websocket("/scene/ws")
    async def scene_socket(websocket: WebSocket, token: str | None = None) -> None:
        app: AppState = websocket.app.state.sonospine
        try:
            await run_in_threadpool(_authorize_scene, app, token)
        except BackendError as e:
            await websocket.close(code=4401 if e.status_code == 401 else 4403)
            return
        service = await _slot(websocket.app).get(websocket.app)
        try:
            await _relay_scene(websocket, service.port)
        except (WebSocketDisconnect, OSError) as e:
            log.info("scene relay closed: %s", e)

    return router


def install(app: FastAPI) -> None:
    """Mount the console on ``app`` when the ``frontend`` package is installed (else the API runs alone)."""
    static = console_dir()
    if static is None:
        log.info("frontend package not installed: serving the API only")
        return
    app.state.console_scene = _SceneSlot()
    app.mount("/static", StaticFiles(directory=static), name="console-static")
    app.include_router(_router(static))
