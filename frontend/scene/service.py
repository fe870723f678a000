"""The scene service: a viser server on a private loopback port, fed from the backend's telemetry hub.

It runs beside the API in the backend process and never on the control loop's path: the worker publishes to
the hub whether or not anyone watches; this service subscribes to each active scan like a browser would, keeps
only the newest sample and frame (older ones are simply replaced), and draws at most ``DRAW_HZ`` on its own
thread. The scan shown is the most recently started one.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import viser

from frontend.scene.geometry import geometry_for
from frontend.scene.scene import ConsoleScene, pose_from_telemetry

if TYPE_CHECKING:
    from backend.api.state import AppState

log = logging.getLogger(__name__)

DRAW_HZ = 15.0  # the 3D view follows the probe; the force plots are the fast path (≥ 20 Hz, in the page)
WATCH_PERIOD_S = 0.25  # how often the service looks for newly started scans


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SceneService:
    def __init__(self, state: AppState) -> None:
        self._state = state
        self.server = viser.ViserServer(host="127.0.0.1", port=_free_port(), label="SonoSpine", verbose=False)
        self.port = self.server.get_port()
        self.scene = ConsoleScene(self.server)
        self._shown: int | None = None
        self._latest: dict[str, dict[str, Any] | None] = {"telemetry": None, "frame": None}
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._subscribed: set[int] = set()
        self._drawer = threading.Thread(target=self._draw_loop, name="scene-draw", daemon=True)
        self._drawer.start()

    def client_html(self) -> str:
        return (Path(viser.__file__).parent / "client" / "build" / "index.html").read_text()

    # feed (event loop) -------------------------------------------------------------------------------------

    def attach(self, loop: asyncio.AbstractEventLoop) -> None:
        self._tasks.append(loop.create_task(self._watch()))

    async def _watch(self) -> None:
        while not self._closing.is_set():
            for scan_id in self._state.supervisor.active_scan_ids():
                if scan_id not in self._subscribed:
                    self._subscribed.add(scan_id)
                    self._tasks.append(asyncio.get_running_loop().create_task(self._follow(scan_id)))
            await asyncio.sleep(WATCH_PERIOD_S)

    async def _follow(self, scan_id: int) -> None:
        worker = self._state.supervisor.worker(scan_id)
        if worker is None:
            return
        start = worker.start_command
        geometry = await asyncio.to_thread(geometry_for, start.job, dict(start.params))
        await asyncio.to_thread(self.scene.show_job, scan_id, start.job, geometry)
        self._shown = scan_id
        sub = self._state.hub.subscribe(scan_id)
        try:
            while True:
                message = await sub.queue.get()
                if self._shown != scan_id:
                    continue  # a newer scan took the scene
                kind = message.get("type")
                if kind in self._latest:
                    self._latest[kind] = message
                    self._wake.set()
                elif kind == "end":
                    return
        finally:
            self._state.hub.unsubscribe(sub)

    # drawing (own thread) ----------------------------------------------------------------------------------

    def _draw_loop(self) -> None:
        while not self._closing.is_set():
            self._wake.wait(1.0)
            self._wake.clear()
            telemetry, self._latest["telemetry"] = self._latest["telemetry"], None
            frame, self._latest["frame"] = self._latest["frame"], None
            try:
                if telemetry is not None:
                    T = pose_from_telemetry(telemetry, self.scene.geometry.R_world_probe_default)
                    if T is not None:
                        self.scene.update_pose(T, str(telemetry.get("state")), telemetry.get("force_n"))
                if frame is not None:
                    self.scene.update_frame(frame)
            except Exception:  # a drawing bug must not stop the scene (nor ever reach the scan)
                log.exception("scene update failed")
            self._closing.wait(1.0 / DRAW_HZ)

    def close(self) -> None:
        self._closing.set()
        self._wake.set()
        for task in self._tasks:
            task.cancel()
        self._drawer.join(2.0)
        with contextlib.suppress(Exception):
            self.server.stop()


async def start_scene(state: AppState, loop: asyncio.AbstractEventLoop) -> SceneService:
    """Start the viser server (its own thread) and begin following the hub on ``loop``."""
    service = await asyncio.to_thread(SceneService, state)
    service.attach(loop)
    log.info("3D scene on 127.0.0.1:%s (reached through /scene/)", service.port)
    return service
