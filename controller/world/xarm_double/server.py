"""``XArmDouble``: the controller box's physics thread, its TCP server (the SDK's calls) and its FT300 pty.

The physics runs in real time: each step is taken when the wall clock reaches it. When the machine cannot keep up
the double falls behind rather than skipping physics (a step is never dropped), and says by how much
(``lag_s``, ``late_steps``); a lag over ``max_lag_s`` is forgiven at once (the double's time then runs slower than
the wall, counted in ``resyncs``) so that it does not race to catch up.

Each client connection gets a thread that answers its requests in order and a report every 1/``report_hz`` s
(the SDK's report stream; its properties lag the commands by up to that period).
"""

from __future__ import annotations

import contextlib
import inspect
import math
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from controller.errors import ConfigError, XArmDoubleError
from controller.robots.sim import SimRobot
from controller.robots.xarm.double import wire
from controller.world.xarm_double.box import BoxConfig, ControllerBox
from controller.world.xarm_double.ft300_pty import FT300Pty

# The calls a client may make: the SDK's (XArmSdk) and the world's hand (double_*). Nothing else is dispatched.
SDK_CALLS = (
    "motion_enable", "set_mode", "set_state", "get_err_warn_code", "clean_error", "clean_warn",
    "set_servo_angle_j", "get_servo_angle", "get_joint_states", "get_position",
    "set_collision_sensitivity", "set_tcp_offset", "set_reduced_mode", "set_reduced_max_tcp_speed",
    "set_reduced_tcp_boundary", "set_ft_sensor_enable", "set_ft_sensor_zero", "get_ft_sensor_data",
)  # fmt: skip
WORLD_CALLS = (
    "double_push",
    "double_press_estop",
    "double_release_estop",
    "double_raise_error",
    "double_raise_warning",
)


@dataclass(frozen=True)
class DoubleConfig:
    host: str = "127.0.0.1"
    port: int = 0  # 0: any free port (``XArmDouble.port`` says which)
    report_hz: float = 10.0  # the SDK's report stream (its properties follow it)
    ft_pty: bool = False
    ft_rate_hz: float = 100.0
    max_lag_s: float = 0.1
    box: BoxConfig = field(default_factory=BoxConfig)

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"double.port={self.port}; allowed 0–65535")
        if not 1.0 <= self.report_hz <= 250.0:
            raise ConfigError(f"double.report_hz={self.report_hz}; allowed 1–250 Hz")
        if not 10.0 <= self.ft_rate_hz <= 1000.0:
            raise ConfigError(f"double.ft_rate_hz={self.ft_rate_hz}; allowed 10–1000 Hz")


@dataclass(frozen=True)
class DoubleStats:
    time_s: float  # the double's simulated time
    wall_s: float
    steps: int
    late_steps: int  # steps taken after their wall-clock time
    resyncs: int  # times the lag passed max_lag_s and was forgiven
    max_lag_s: float
    ft300_frames: int
    clients_served: int


class XArmDouble:
    def __init__(self, robot: SimRobot, config: DoubleConfig | None = None) -> None:
        self.config = config or DoubleConfig()
        self.box = ControllerBox(robot, self.config.box)
        self.ft300: FT300Pty | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._failure: BaseException | None = None
        self._clients: list[socket.socket] = []
        self._clients_lock = threading.Lock()
        self._late, self._resyncs, self._max_lag, self._served = 0, 0, 0.0, 0
        self._t0 = 0.0
        self._listener = socket.create_server((self.config.host, self.config.port))
        self.host, self.port = self._listener.getsockname()[:2]

    @property
    def address(self) -> str:
        return f"double://{self.host}:{self.port}"

    # ----- lifecycle -----

    def start(self) -> None:
        # The physics thread owns PyBullet; make the interpreter switch threads often so replies are not held
        # behind a step for the default 5 ms.
        sys.setswitchinterval(0.0005)
        threading.Thread(target=self._physics, name="double-physics", daemon=True).start()
        if not self._ready.wait(timeout=60.0) or self._failure is not None:
            raise XArmDoubleError(f"the double's world did not start: {self._failure}")
        if self.config.ft_pty:
            self.ft300 = FT300Pty(self.box.ft300_wrench_sensor, self.config.ft_rate_hz)
            self.ft300.start()
        threading.Thread(target=self._accept, name="double-accept", daemon=True).start()

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._listener.close()
        self.drop_clients()
        if self.ft300 is not None:
            self.ft300.close()

    def drop_clients(self) -> None:
        """Close every client connection (a pulled cable); new connections are still accepted."""
        with self._clients_lock:
            clients, self._clients = self._clients, []
        for sock in clients:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()

    def stats(self) -> DoubleStats:
        frames = self.ft300.frames_sent if self.ft300 is not None else 0
        return DoubleStats(
            time_s=round(self.box.time_s, 4),
            wall_s=round(time.monotonic() - self._t0, 4),
            steps=self.box.steps,
            late_steps=self._late,
            resyncs=self._resyncs,
            max_lag_s=round(self._max_lag, 4),
            ft300_frames=frames,
            clients_served=self._served,
        )

    # ----- physics -----

    def _physics(self) -> None:
        try:
            self.box.start()
            self.box.step()  # the first step compiles the sensor's kernels (seconds): before real time starts
        except BaseException as exc:  # reported by start()
            self._failure = exc
            self._ready.set()
            return
        self._ready.set()
        dt = self.config.box.physics_dt_s
        self._t0 = time.monotonic()
        due = self._t0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now < due:
                    time.sleep(due - now)
                    continue
                lag = now - due
                if lag > dt:
                    self._late += 1
                self._max_lag = max(self._max_lag, lag)
                if lag > self.config.max_lag_s:
                    self._resyncs += 1
                    due = now
                self.box.step()
                due += dt
        finally:
            self.box.robot.disconnect()

    # ----- network -----

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                sock, _ = self._listener.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._clients_lock:
                self._clients.append(sock)
                self._served += 1
            threading.Thread(target=self._serve, args=(sock,), name="double-client", daemon=True).start()

    def _serve(self, sock: socket.socket) -> None:
        send_lock = threading.Lock()
        gone = threading.Event()

        def send(message: dict[str, Any]) -> None:
            data = wire.encode(message)
            with send_lock:
                sock.sendall(data)

        def reports() -> None:
            period = 1.0 / self.config.report_hz
            while not gone.is_set() and not self._stop.is_set():
                try:
                    send({"report": self.box.report()})
                except OSError:
                    return
                gone.wait(period)

        threading.Thread(target=reports, name="double-report", daemon=True).start()
        try:
            while not self._stop.is_set():
                request = wire.receive(sock)
                if request is None:
                    return
                send(self._answer(request))
        except (OSError, XArmDoubleError):
            return
        finally:
            gone.set()
            with self._clients_lock:
                if sock in self._clients:
                    self._clients.remove(sock)
            sock.close()

    def _answer(self, request: dict[str, Any]) -> dict[str, Any]:
        rid, call = request.get("id"), request.get("call")
        args, kwargs = request.get("args") or [], request.get("kwargs") or {}
        if call == "double_drop_clients":
            threading.Timer(0.01, self.drop_clients).start()  # after this reply has gone out
            return {"id": rid, "result": 0}
        if call in ("double_kill_ft300", "double_revive_ft300"):
            if self.ft300 is not None:
                self.ft300.kill() if call == "double_kill_ft300" else self.ft300.revive()
            return {"id": rid, "result": 0}
        if call == "double_status":
            return {"id": rid, "result": {**self.box.status(), "stats": self.stats().__dict__}}
        if call not in SDK_CALLS and call not in WORLD_CALLS:
            return {"id": rid, "error": f"the double has no call {call!r}"}
        method = getattr(self.box, str(call))
        try:
            inspect.signature(method).bind(*args, **kwargs)
        except TypeError as exc:
            return {"id": rid, "error": f"{call}: {exc}"}
        try:
            result = method(*args, **kwargs)
        except (TypeError, ValueError, IndexError) as exc:  # arguments of the wrong kind: refused, the box unchanged
            return {"id": rid, "error": f"{call}: {type(exc).__name__}: {exc}"}
        if isinstance(result, float) and not math.isfinite(result):
            return {"id": rid, "error": f"{call} gave a non-finite result"}
        return {"id": rid, "result": result}
