"""The browser console on the API's own origin: page routes, static files, and the embedded 3D scene.

The console is plain files in ``frontend/static`` (no build step) that talk to ``/api/v1`` like any other client.
Every console path (``/patients/7``, ``/scans/3/live``, ...) returns the same page shell; its script picks the page.

The 3D scene is a viser server in its own process (``python -m frontend.scene``) on a private loopback port,
started the first time a signed-in browser connects to ``/scene/ws`` (so the API's own tests never start one),
and fed from the telemetry hub. The browser reaches it through ``/scene/ws``, a same-origin WebSocket relay that
authenticates like every other route (``backend.api.deps``: a single-use ticket, never a token in the URL); the
viser port itself is never exposed. Its own process, because loading meshes, IK and viser's encoding must never
hold this interpreter while a worker waits for its heartbeat.

Teaching is for technicians and admins: the relay opens their connections on the scene's ``/teach`` path (the
scene gives those, and only those, the teach controls) and everyone else's on ``/view``, and from a viewer it
passes on only what viewing needs (camera moves), dropping any button press, slider or handle drag.

Imports point backend ← frontend: this module finds the console's files by path and starts the scene by module
name; it imports no frontend code.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import functools
import hashlib
import html
import importlib.util
import json
import logging
import re
import socket
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request, WebSocket
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool
from starlette.websockets import WebSocketDisconnect

from backend.api.deps import SceneViewer
from backend.api.state import AppState
from backend.db.tables import DemonstrationSession, Robot, RobotKind, Role, SessionState, User
from backend.errors import BackendError, Unavailable
from backend.services import demonstrations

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
    "/worklist",
    "/audit",
)
SCENE_MODULE = "frontend.scene"
TEACH_ROLES = (Role.admin, Role.technician)
# What a viewer's browser may send the scene (viser's message types): its camera, and answers to the scene's own
# requests. Button presses, sliders, form input and handle drags are the teachers' only.
VIEWER_MESSAGES = frozenset({"ViewerCameraMessage", "GetRenderResponseMessage", "LocalStorageGetItemResponseMessage"})


def console_dir() -> Path | None:
    """``frontend/static`` of the installed ``frontend`` package, or None when the console is not installed."""
    spec = importlib.util.find_spec("frontend")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "static"
    return path if (path / "index.html").is_file() else None


class SceneProcess:
    """The scene's own process (``python -m frontend.scene``) and the feed that keeps it current.

    The feed follows each active scan on the telemetry hub, as a browser would, and writes JSON lines to the
    process's stdin: a ``scan`` line (job and parameters, for the geometry) when a scan starts, then its
    ``telemetry`` (thinned to ``FEED_TELEMETRY_HZ``), ``frame`` and ``end`` messages. Writes never wait: while
    the process is behind (more than ``FEED_BUFFER_BYTES`` unsent), messages are dropped.
    """

    FEED_TELEMETRY_HZ = 20.0
    FEED_BUFFER_BYTES = 1 << 20
    WATCH_PERIOD_S = 0.25
    TEACH_CHECK_EVERY = 4  # look for recording teach sessions once a second
    START_TIMEOUT_S = 60.0
    # A demonstration comes back as one JSON line of ~11 kB per second of recording: asyncio's default 64 KiB
    # cap on a line was a 6 s recording, and a longer one ended the reader without a word.
    LINE_LIMIT_BYTES = 64 << 20

    def __init__(self, state: AppState) -> None:
        self._state = state
        self.port = _free_port()
        self._proc: asyncio.subprocess.Process | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._followed: set[int] = set()
        self.dropped = 0

    async def start(self) -> None:
        log_path = self._state.settings.data_dir / "scene.log"
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with log_path.open("ab") as log_file:
            self._proc = await self._spawn([sys.executable, "-m", SCENE_MODULE, "--port", str(self.port)], log_file)
        deadline = asyncio.get_running_loop().time() + self.START_TIMEOUT_S
        while True:
            try:  # ready when its HTTP side answers (a bare connect would leave viser a broken handshake to log)
                reader, writer = await asyncio.open_connection("127.0.0.1", self.port)
                writer.write(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
                await writer.drain()
                answered = await reader.readline()
                writer.close()
                if answered.startswith(b"HTTP/"):
                    break
                await asyncio.sleep(0.2)
            except OSError:
                if self._proc.returncode is not None or asyncio.get_running_loop().time() > deadline:
                    raise Unavailable(f"the 3D scene process did not start; see {log_path}") from None
                await asyncio.sleep(0.2)
        self._tasks.append(asyncio.create_task(self._watch()))
        self._tasks.append(asyncio.create_task(self._read_back(log_path)))
        log.info("3D scene process %s on 127.0.0.1:%s", self._proc.pid, self.port)

    async def _spawn(self, argv: list[str], log_file: Any) -> asyncio.subprocess.Process:
        return await asyncio.create_subprocess_exec(
            *argv,
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,  # JSON lines back: demonstrations recorded in the 3D view
            stderr=log_file,
            start_new_session=True,  # a Ctrl-C for the backend reaches it through the closed stdin instead
            limit=self.LINE_LIMIT_BYTES,
        )

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.returncode is None

    def _send(self, message: dict[str, Any]) -> None:
        if not self.alive or self._proc is None or self._proc.stdin is None:
            return
        if self._proc.stdin.transport.get_write_buffer_size() > self.FEED_BUFFER_BYTES:
            self.dropped += 1
            return
        self._proc.stdin.write(json.dumps(message, separators=(",", ":")).encode() + b"\n")

    async def _watch(self) -> None:
        teaching: set[int] = set()
        checks = 0
        while self.alive:
            for scan_id in self._state.supervisor.active_scan_ids():
                if scan_id not in self._followed:
                    self._followed.add(scan_id)
                    self._tasks.append(asyncio.create_task(self._follow(scan_id)))
            if checks % self.TEACH_CHECK_EVERY == 0:
                now = await run_in_threadpool(_recording_sim_sessions, self._state)
                for session_id, phantom in now.items():
                    if session_id not in teaching:
                        self._send({"type": "teach", "session_id": session_id, "phantom_name": phantom})
                for session_id in teaching - now.keys():
                    self._send({"type": "teach_end", "session_id": session_id})
                teaching = set(now)
            checks += 1
            await asyncio.sleep(self.WATCH_PERIOD_S)

    async def _read_back(self, log_path: Path) -> None:
        """Demonstrations the technician recorded in the 3D view, stored in their session like any recording."""
        assert self._proc is not None and self._proc.stdout is not None
        while True:
            try:
                line = await self._proc.stdout.readline()
            except ValueError:  # over LINE_LIMIT_BYTES: that line is dropped, the next ones are still read
                log.error("a message from the 3D scene over %d bytes was dropped", self.LINE_LIMIT_BYTES)
                continue
            if not line:
                return
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                with log_path.open("ab") as log_file:  # the scene's libraries may print; keep it with its log
                    log_file.write(line)
                continue
            if isinstance(message, dict) and message.get("type") == "demonstration":
                try:
                    await run_in_threadpool(_store_demonstration, self._state, message)
                except BackendError as e:
                    log.warning("demonstration from the 3D view not stored: %s", e.message)

    async def _follow(self, scan_id: int) -> None:
        worker = self._state.supervisor.worker(scan_id)
        if worker is None:
            return
        start = worker.start_command
        self._send({"type": "scan", "scan_id": scan_id, "job": start.job, "params": start.params})
        period_s, last_s = 1.0 / self.FEED_TELEMETRY_HZ, 0.0
        sub = self._state.hub.subscribe(scan_id)
        try:
            while self.alive:
                message = await sub.queue.get()
                if message.get("type") == "telemetry":
                    now = asyncio.get_running_loop().time()
                    if now - last_s < period_s:
                        continue  # the scene draws at ~15 Hz; a newer sample follows within milliseconds
                    last_s = now
                self._send(message)
                if message.get("type") == "end":
                    return
        finally:
            self._state.hub.unsubscribe(sub)

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        proc = self._proc
        if proc is None or proc.returncode is not None:
            return
        if proc.stdin is not None:
            proc.stdin.close()  # end of input: the process stops its server and exits
        try:
            await asyncio.wait_for(proc.wait(), 5.0)
        except TimeoutError:
            proc.kill()
            await proc.wait()


def _recording_sim_sessions(state: AppState) -> dict[int, str]:
    """Teach sessions recording on a simulated robot: the scene offers them its drag handle."""
    with state.sessions() as db:
        rows = db.execute(
            select(DemonstrationSession.id, DemonstrationSession.phantom_name)
            .join(Robot, Robot.id == DemonstrationSession.robot_id)
            .where(DemonstrationSession.state == SessionState.recording, Robot.kind == RobotKind.sim)
        ).all()
    return {int(session_id): phantom or "" for session_id, phantom in rows}


def _store_demonstration(state: AppState, message: dict[str, Any]) -> None:
    """Add a demonstration recorded in the 3D view to its session, as the session's technician."""
    session_id = int(message["session_id"])
    with state.sessions() as db:
        session = demonstrations.load_session(db, session_id)
        technician = db.get(User, session.technician_id)
        demo = demonstrations.parse(message.get("document") or {})
        demonstrations.add(db, state.store, session_id, demo, technician)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# Put first into viser's page: its frame-rate limit (``?fps=N``, for software WebGL) and its notices' placement.
SCENE_HEAD = '<script src="/static/js/scene-rate.js"></script><link rel="stylesheet" href="/static/css/scene.css">'


def viser_client_html() -> str:
    """viser's browser client (one self-contained page) from the installed package, found without importing it,
    with ``SCENE_HEAD`` at the start of its head."""
    spec = importlib.util.find_spec("viser")
    if spec is None or not spec.submodule_search_locations:
        raise Unavailable("the 3D scene needs the viser package (pinned in pyproject.toml); it is not installed")
    page = (Path(next(iter(spec.submodule_search_locations))) / "client" / "build" / "index.html").read_text()
    return page.replace("<head>", "<head>" + SCENE_HEAD, 1)


class _SceneSlot:
    """The scene process of one app, started at most once (lazily), restarted if it died."""

    def __init__(self) -> None:
        self.process: SceneProcess | None = None
        self.prestart: asyncio.Task[None] | None = None
        self._lock = asyncio.Lock()

    async def get(self, app: FastAPI) -> SceneProcess:
        async with self._lock:
            if self.process is None or not self.process.alive:
                process = SceneProcess(app.state.sonospine)
                await process.start()
                self.process = process
            return self.process

    async def close(self) -> None:
        if self.prestart is not None:
            with contextlib.suppress(Exception):
                await self.prestart
        if self.process is not None:
            await self.process.close()
            self.process = None


def _slot(app: Any) -> _SceneSlot:
    slot: _SceneSlot = app.state.console_scene
    return slot


def _prestart_scene(app: Any) -> None:
    """Start the scene process when the console is first opened, not when a scan's live view first needs it: its
    start-up (imports, meshes) then does not compete for the CPU with a scan that is just starting."""
    slot = _slot(app)
    if slot.process is None and slot.prestart is None:
        slot.prestart = asyncio.create_task(_prestart(app, slot))


async def _prestart(app: Any, slot: _SceneSlot) -> None:
    try:
        await slot.get(app)
    except Exception as e:  # the console works without its 3D scene; /scene/ws retries and reports
        log.warning("3D scene not started: %s", e)


def viewer_may_send(frame: bytes) -> bool:
    """Whether a frame from a viewer's browser is one viewing needs (viser's client frames are msgpack maps)."""
    import msgspec

    try:
        message = msgspec.msgpack.decode(frame)
    except msgspec.DecodeError:
        return False
    return isinstance(message, dict) and message.get("type") in VIEWER_MESSAGES


async def _relay_scene(websocket: WebSocket, port: int, teacher: bool) -> None:
    """Copy frames both ways between the browser and the local viser server until either side closes."""
    import websockets

    protocols = list(websocket.scope.get("subprotocols") or [])
    path = "/teach" if teacher else "/view"
    async with websockets.connect(
        f"ws://127.0.0.1:{port}{path}",
        subprotocols=protocols or None,
        max_size=None,
        open_timeout=10,
        compression=None,  # loopback: compressing the meshes twice would only cost CPU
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
                frame = message.get("bytes")
                if frame is not None and (teacher or viewer_may_send(frame)):
                    await upstream.send(frame)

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
            await _slot(app).close()

    router = APIRouter(include_in_schema=False, lifespan=lifespan)
    shell = static / "index.html"

    async def page(request: Request) -> FileResponse:
        _prestart_scene(request.app)
        return FileResponse(shell, media_type="text/html", headers={"Cache-Control": "no-cache"})

    for path in PAGE_PATHS:
        router.add_api_route(path, page, methods=["GET"], response_class=FileResponse)

    @router.get("/favicon.ico", response_class=FileResponse)
    async def favicon() -> FileResponse:
        """What browsers ask for on pages that name no icon (the API's JSON, the docs)."""
        return FileResponse(static / "favicon.svg", media_type="image/svg+xml")

    @router.get("/docs", response_class=FileResponse)
    async def api_docs() -> FileResponse:
        """The API documentation (Swagger UI from the package); the page fetches /openapi.json with the user's
        token, and sends a visitor who is not signed in to the sign-in page."""
        return FileResponse(static / "docs.html", media_type="text/html", headers={"Cache-Control": "no-cache"})

    @router.get("/scene/", response_class=HTMLResponse)
    async def scene_client(request: Request) -> Response:
        """viser's own browser client (one self-contained page), served from this origin. Public, like the console's
        files: the scene itself is started and reached only through the authenticated ``/scene/ws``."""
        return HTMLResponse(viser_client_html(), headers={"Cache-Control": "no-cache"})

    @router.websocket("/scene/ws")
    async def scene_socket(websocket: WebSocket, user: SceneViewer) -> None:
        process = await _slot(websocket.app).get(websocket.app)
        try:
            await _relay_scene(websocket, process.port, teacher=user.role in TEACH_ROLES)
        except (WebSocketDisconnect, OSError) as e:
            log.info("scene relay closed: %s", e)

    return router


@functools.cache
def scene_script_hashes() -> tuple[str, ...]:
    """SHA-256 (base64) of the scripts viser's client page runs: its inline bootstrap and the application it
    unpacks and inserts as an inline module. The scene page's Content-Security-Policy allows exactly these."""
    if importlib.util.find_spec("viser") is None:
        return ()
    page = viser_client_html()
    match = re.search(r'<script data-p="([^"]*)" data-ss="(\d+)" data-cs="(\d+)">(.*?)</script>', page, re.S)
    if match is None:
        log.error("viser's client page has an unexpected layout; the 3D scene will be blocked by its CSP")
        return ()
    payload, style_len, code_len, bootstrap = html.unescape(match[1]), int(match[2]), int(match[3]), match[4]
    code = _viser_unpack(payload)[style_len : style_len + code_len]
    return tuple(base64.b64encode(hashlib.sha256(b).digest()).decode() for b in (bootstrap.encode(), code))


_VISER_ALPHABET = "!#$%()*+,-./0123456789:;=?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_abcdefghijklmnopqrstuvwxyz{|}~"


def _viser_unpack(payload: str) -> bytes:
    """The bootstrap's own decoding: base-88 text (5 characters → 4 bytes), then zstd."""
    import zstandard  # viser's own dependency

    value_of = {c: i for i, c in enumerate(_VISER_ALPHABET)}
    out = bytearray()
    whole = len(payload) - len(payload) % 5
    for i in range(0, whole, 5):
        v = 0
        for c in payload[i : i + 5]:
            v = v * 88 + value_of[c]
        out += v.to_bytes(4, "big")
    rest = payload[whole:]
    if rest:
        v = 0
        for c in rest:
            v = v * 88 + value_of[c]
        out += v.to_bytes(len(rest) - 1, "big")
    return zstandard.ZstdDecompressor().decompress(bytes(out), max_output_size=64 << 20)


def install(app: FastAPI) -> None:
    """Mount the console on ``app`` when the ``frontend`` package is installed (else the API runs alone)."""
    static = console_dir()
    if static is None:
        log.info("frontend package not installed: serving the API only")
        return
    app.state.console_scene = _SceneSlot()
    app.mount("/static", StaticFiles(directory=static), name="console-static")
    app.include_router(_router(static))
