"""The scene process: a viser server on a loopback port, drawing what the backend feeds it on standard input.

The backend (``backend.api.frontend``) starts this process the first time a browser opens the 3D scene and
writes JSON lines to its stdin: ``{"type": "scan", "scan_id", "job", "params"}`` when a scan starts, then the
scan's ``telemetry`` and ``frame`` messages as the telemetry WebSocket carries them (thinned to the rate drawn
here), and ``end``. A separate process, so that loading meshes, IK and viser's encoding never take the
backend's interpreter from its worker heartbeats; end of input (the backend is gone) ends it.

Only the newest sample and frame are kept; drawing runs at most ``DRAW_HZ``.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import threading
from typing import IO, Any

import viser

from frontend.scene.geometry import geometry_for, teach_geometry
from frontend.scene.scene import ConsoleScene, pose_from_telemetry
from frontend.scene.teach import TeachDriver, TeachPanel

log = logging.getLogger(__name__)

SCENE_NICENESS = 10
DRAW_HZ = 15.0  # the 3D view follows the probe; the page's force plots are the fast path (≥ 20 Hz)


class SceneFeed:
    """The newest of each kind of message from the backend, filled by a reader thread."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._stream = stream
        self._lock = threading.Lock()
        self.wake = threading.Event()
        self.closed = threading.Event()
        self._latest: dict[str, dict[str, Any] | None] = {"scan": None, "telemetry": None, "frame": None}
        self.teach: list[dict[str, Any]] = []  # teach / teach_end messages, in order (never dropped)
        threading.Thread(target=self._read, name="scene-feed", daemon=True).start()

    def _read(self) -> None:
        try:
            for line in self._stream:
                try:
                    message = json.loads(line)
                except json.JSONDecodeError:
                    log.warning("scene feed: not JSON: %r", line[:80])
                    continue
                kind = message.get("type")
                with self._lock:
                    if kind == "scan":
                        self._latest = {"scan": message, "telemetry": None, "frame": None}
                    elif kind in ("telemetry", "frame"):
                        self._latest[kind] = message
                    elif kind in ("teach", "teach_end"):
                        self.teach.append(message)
                self.wake.set()
        finally:
            self.closed.set()
            self.wake.set()

    def take_teach(self) -> list[dict[str, Any]]:
        with self._lock:
            out, self.teach = self.teach, []
        return out

    def take(self) -> dict[str, dict[str, Any] | None]:
        with self._lock:
            latest = dict(self._latest)
            self._latest = {"scan": None, "telemetry": None, "frame": None}
        return latest


def run(port: int, stream: IO[bytes]) -> None:
    # The scene is the least urgent process on the machine: the control worker and the backend that supervises it
    # (heartbeats every 50 ms) must get the CPU first when it is short.
    os.nice(SCENE_NICENESS)
    server = viser.ViserServer(host="127.0.0.1", port=port, label="SonoSpine", verbose=False)
    scene = ConsoleScene(server)
    feed = SceneFeed(stream)
    panel = TeachPanel(server)
    log.info("scene ready on 127.0.0.1:%s", server.get_port())
    teaching: TeachDriver | None = None
    while not feed.closed.is_set():
        feed.wake.wait(1.0)
        feed.wake.clear()
        latest = feed.take()
        try:
            for message in feed.take_teach():
                teaching = _teach_message(server, scene, panel, teaching, message)
            if (scan := latest["scan"]) is not None:
                geometry = geometry_for(str(scan["job"]), dict(scan.get("params") or {}))
                scene.show_job(int(scan["scan_id"]), str(scan["job"]), geometry)
            if (telemetry := latest["telemetry"]) is not None:
                T = pose_from_telemetry(telemetry, scene.geometry.R_world_probe_default)
                if T is not None:
                    scene.update_pose(T, str(telemetry.get("state")), telemetry.get("force_n"))
            if (frame := latest["frame"]) is not None:
                scene.update_frame(frame)
        except Exception:  # one bad message must not end the scene
            log.exception("scene update failed")
        feed.closed.wait(1.0 / DRAW_HZ)
    if teaching is not None:
        teaching.close()
    server.stop()


def send_to_backend(message: dict[str, Any]) -> None:
    """One JSON line on stdout: how the scene hands a recorded demonstration to the backend."""
    with _STDOUT_LOCK:
        sys.stdout.write(json.dumps(message, separators=(",", ":")) + "\n")
        sys.stdout.flush()


_STDOUT_LOCK = threading.Lock()


def _teach_message(
    server: viser.ViserServer,
    scene: ConsoleScene,
    panel: TeachPanel,
    teaching: TeachDriver | None,
    message: dict[str, Any],
) -> TeachDriver | None:
    session_id = int(message["session_id"])
    if message["type"] == "teach_end":
        if teaching is not None and teaching.session_id == session_id:
            teaching.close()
            return None
        return teaching
    if teaching is not None:
        if teaching.session_id == session_id:
            return teaching
        teaching.close()
    phantom = str(message.get("phantom_name") or "")
    driver = TeachDriver(server, panel, scene.draw_arm_q, session_id, phantom, send_to_backend)
    geometry = teach_geometry(driver.skin_obj, driver.T_world_patient)
    scene.show_teach(session_id, geometry)
    scene.frame_teach(geometry, driver.T_start)
    driver.start()
    return driver


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m frontend.scene", description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, required=True, help="loopback port for the viser server")
    args = parser.parse_args(argv)
    # Logs go to stderr; stdout carries only the JSON lines for the backend (``send_to_backend``).
    logging.basicConfig(stream=sys.stderr, level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    run(args.port, sys.stdin.buffer)
