"""Teach mode in the 3D view: the technician drags a handle, the simulated arm follows it in teach mode, and the
recorder samples it at 20 Hz.

While a teach session records on a simulated robot, the scene runs ``SimTeachSession`` (gravity-compensated arm
guided by a hand spring towards the handle's pose, pressing with the force set on the slider) over the session's
back, in its own thread, paced to real time, and only while a teacher's browser shows the scene: the controls go to
technicians and admins only (``TeachPanel``), never to a clinician watching a scan. "Start recording" starts
a ``DemoRecorder``; "Stop and save" finishes it and hands the ``sonospine.demo/1`` document to
``on_demonstration`` (the scene process passes it to the backend, which stores it in the session like any
recording).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import numpy.typing as npt
import viser
from scipy.spatial.transform import Rotation

from controller.impedance.back import ParametricBack, default_phantom_back
from controller.impedance.demonstration import Provenance, to_document
from controller.impedance.expert import SimulatedExpert
from controller.impedance.recorder import DemoRecorder
from controller.impedance.teach import Q_SEED_DOWN_RAD, SimTeachSession, back_scene
from controller.robots.base import Observation

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
DRAW_PERIOD_S = 1.0 / 15.0
MAX_PRESS_N = 15.0
HANDLE_SCALE = 0.3  # the drag handle's size in the view [m]: big enough to grab at the distance the view frames
SPEED_WINDOW_S = 1.0  # the simulation's speed against real time is measured over this much wall time


def _wxyz(R: FloatArray) -> FloatArray:
    return np.asarray(Rotation.from_matrix(R).as_quat(scalar_first=True))


TEACH_PATH = "/teach"
"""The backend's relay opens a technician's or admin's connection to the scene on this path, anyone else's on
``/view`` (``backend.api.frontend``); only the former get the teach controls."""


def opened_as_teacher(server: viser.ViserServer, client: viser.ClientHandle) -> bool:
    """Whether the relay opened this client's connection as a teacher's (the path of its WebSocket request).

    viser does not hand the request to its client handles, so this reads its connection table (an internal of the
    pinned viser 1.1.1). Should that change, nobody gets the controls (fail closed), and a test says so. The relay
    also drops every control message a non-teacher's browser sends, so hiding is not the only guard."""
    try:
        connection = server._websock_server._live_connections[client.client_id]
        request = connection.request
        return request is not None and urlsplit(str(request.path)).path == TEACH_PATH
    except (AttributeError, KeyError, TypeError):
        return False


@dataclass
class _Controls:
    folder: Any
    press: Any
    record: Any
    save: Any
    status: Any


class TeachPanel:
    """The teach controls, one set per teaching client and none for anyone else (a clinician watching a scan sees
    the scene, not the Record buttons), shown while a session records.

    Each set is made in the client's connect callback, before viser sends that client anything, so it never
    receives an element's update before the element (the race a shared set made at run time would have). The
    panel keeps the state every set shows (visible, press, recording, status) and the buttons call whichever
    driver is current.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        is_teacher: Callable[[viser.ViserServer, viser.ClientHandle], bool] = opened_as_teacher,
    ) -> None:
        self._server = server
        self._is_teacher = is_teacher
        self._lock = threading.Lock()
        self._controls: dict[int, _Controls] = {}
        self.driver: TeachDriver | None = None
        self.visible = False
        self.press_n = 10.0
        self.recording = False
        self.status = "Drag the handle: the arm follows in teach mode."
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    @property
    def teacher_clients(self) -> list[int]:
        with self._lock:
            return sorted(self._controls)

    def _connect(self, client: viser.ClientHandle) -> None:
        if not self._is_teacher(self._server, client):
            return
        gui = client.gui
        folder = gui.add_folder("Teach mode", visible=self.visible)
        with folder:
            press = gui.add_slider("Press (N)", 0.0, MAX_PRESS_N, 0.5, self.press_n)
            record = gui.add_button("Start recording", disabled=self.recording)
            save = gui.add_button("Stop and save", disabled=not self.recording)
            status = gui.add_markdown(self.status)
        press.on_update(lambda _: self._pressed(float(press.value)))
        record.on_click(lambda _: self.driver.start_recording() if self.driver else None)
        save.on_click(lambda _: self.driver.stop_and_save() if self.driver else None)
        with self._lock:
            self._controls[client.client_id] = _Controls(folder, press, record, save, status)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._controls.pop(client.client_id, None)

    def _each(self) -> list[_Controls]:
        with self._lock:
            return list(self._controls.values())

    def _pressed(self, value_n: float) -> None:
        self.press_n = value_n
        for c in self._each():
            if float(c.press.value) != value_n:
                c.press.value = value_n

    def show(self, visible: bool) -> None:
        self.visible = visible
        for c in self._each():
            c.folder.visible = visible

    def set_press(self, value_n: float) -> None:
        self.press_n = value_n
        for c in self._each():
            c.press.value = value_n

    def set_recording(self, recording: bool) -> None:
        self.recording = recording
        for c in self._each():
            c.record.disabled, c.save.disabled = recording, not recording

    def set_status(self, text: str) -> None:
        self.status = text
        for c in self._each():
            c.status.content = text


class TeachDriver:
    """One teach session in the scene: the simulation, the handle and its GUI, and the recorder."""

    def __init__(
        self,
        server: viser.ViserServer,
        panel: TeachPanel,
        draw_arm: Callable[[FloatArray, FloatArray], None],
        session_id: int,
        phantom_name: str,
        on_demonstration: Callable[[dict[str, Any]], None],
    ) -> None:
        self.session_id = session_id
        self._server = server
        self._phantom_name = phantom_name
        self._on_demonstration = on_demonstration
        self._draw_arm = draw_arm
        back = ParametricBack() if phantom_name == "parametric-back" else default_phantom_back()
        expert = SimulatedExpert(back=back, seed=0)  # only for where the patient lies and where to start
        self._scene = back_scene(back, expert.T_world_P)
        self._scene.robot.connect()
        self._session = SimTeachSession(self._scene.robot, self._scene.model)
        T_start, press_n = expert.guide(0, 0.0)
        ik = self._scene.model.inverse_kinematics(T_start, Q_SEED_DOWN_RAD)
        self._scene.robot.reset_joint_state(ik.q_rad)
        self._session.enter_teach_mode()
        self._T_target = T_start.copy()
        self._recorder: DemoRecorder | None = None
        self._recorded = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.speed = 1.0  # simulated seconds per wall-clock second, measured while running
        self._recording_wall_s: float | None = None
        self.T_start = T_start

        self._handle = server.scene.add_transform_controls(
            "/teach/hand",
            scale=HANDLE_SCALE,
            line_width=4.0,
            depth_test=False,  # drawn over the arm and the skin: always there to grab
            position=T_start[:3, 3],
            wxyz=_wxyz(T_start[:3, :3]),
        )
        self._handle.on_update(self._moved)
        self._panel = panel
        panel.driver = self
        panel.set_press(float(round(press_n)))
        panel.set_recording(False)
        panel.set_status(f"Session {session_id}: drag the handle, the arm follows in teach mode.")
        panel.show(True)
        self.skin_obj, self.T_world_patient = self._scene.skin_obj, self._scene.T_world_patient
        self._thread = threading.Thread(target=self._run, name=f"teach-{session_id}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _moved(self, _: Any) -> None:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(self._handle.wxyz, scalar_first=True).as_matrix()
        T[:3, 3] = self._handle.position
        with self._lock:
            self._T_target = T

    def speed_note(self) -> str:
        """How the simulation keeps time, said plainly when it runs slower than real time."""
        if self.speed >= 0.95:
            return "The simulation runs in real time."
        return (
            f"The simulation runs at {self.speed:.2f}× real time on this machine: the arm follows the handle more "
            "slowly, and the demonstration is timed by the simulated arm (shorter than your dragging)."
        )

    def start_recording(self) -> None:
        with self._lock:
            self._recorder = DemoRecorder(model=self._scene.model)
            self._recording_wall_s = time.monotonic()
        self._panel.set_recording(True)
        self._panel.set_status(f"**Recording** at 20 Hz… {self.speed_note()}")

    def stop_and_save(self) -> None:
        with self._lock:
            recorder, self._recorder = self._recorder, None
            started, self._recording_wall_s = self._recording_wall_s, None
        wall_s = time.monotonic() - started if started is not None else float("nan")
        self._panel.set_recording(False)
        if recorder is None:
            return
        self._recorded += 1
        provenance = Provenance(
            source="teach",
            robot="sim:xarm6-teach",
            phantom=self._phantom_name,
            operator="technician (3D view)",
            notes=f"guided in the console's 3D view, teach session {self.session_id}",
        )
        try:
            demo = recorder.finish(f"teach-{self.session_id}-{self._recorded:03d}", provenance)
        except Exception as e:  # too short, or not a valid demonstration: say so, record again
            self._panel.set_status(f"Not saved: {e}")
            return
        self._on_demonstration({"type": "demonstration", "session_id": self.session_id, "document": to_document(demo)})
        self._panel.set_status(
            f"Saved demonstration {self._recorded} ({demo.duration_s:.1f} s, {demo.n_samples} samples): "
            f"{demo.duration_s:.1f} s of simulated motion for {wall_s:.1f} s of dragging "
            f"(the simulation ran at {demo.duration_s / wall_s:.2f}× real time)."
            if wall_s > 0 and demo.duration_s < 0.95 * wall_s
            else f"Saved demonstration {self._recorded} ({demo.duration_s:.1f} s, {demo.n_samples} samples)."
        )

    def step(self) -> Observation:
        """One teach-mode tick: the hand pulls the probe towards the handle and presses; the recorder samples."""
        with self._lock:
            T, recorder = self._T_target, self._recorder
        self._session.set_guide_target(T, self._panel.press_n)
        obs = self._session.teach_step()
        if recorder is not None:
            recorder.observe(obs)
        return obs

    def _run(self) -> None:
        dt = self._scene.robot.config.dt_s
        next_tick, next_draw = time.monotonic(), 0.0
        window_wall, window_ticks = time.monotonic(), 0
        try:
            while not self._stop.is_set():
                if not self._panel.teacher_clients:  # nobody can guide: don't spend a core on the simulation
                    self._stop.wait(0.2)
                    next_tick = window_wall = time.monotonic()
                    window_ticks = 0
                    continue
                obs = self.step()
                window_ticks += 1
                now = time.monotonic()
                if now - window_wall >= SPEED_WINDOW_S:
                    self.speed = min(1.0, window_ticks * dt / (now - window_wall))
                    window_wall, window_ticks = now, 0
                if now >= next_draw:
                    self._draw_arm(obs.q_rad, obs.T_world_probe)
                    next_draw = now + DRAW_PERIOD_S
                next_tick += dt
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.1:
                    next_tick = time.monotonic()  # fell behind (the scene process is niced): don't catch up
        except Exception:
            log.exception("teach simulation of session %s failed", self.session_id)
            self._panel.set_status("The teach simulation stopped on an error; see scene.log.")

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._handle.remove()
        if self._panel.driver is self:
            self._panel.driver = None
            self._panel.show(False)
        self._scene.robot.disconnect()
