"""``DoubleSdk``: the ``XArmSdk`` Protocol over the double's wire, behaving as ``xarm.wrapper.XArmAPI`` does.

As the SDK: ``connect`` raises a bare ``Exception`` when nothing answers; calls return the controller's codes;
a call on a closed connection returns −1 (not connected) and one whose reply does not come within
``reply_timeout_s`` returns 3 (reply timeout); the properties are filled by a reader thread from the report
stream, so they lag the commands. ``DoubleControl`` is the world's hand on the same wire (tests, fault drills).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from typing import Any
from urllib.parse import urlsplit

from controller.errors import ConfigError, XArmDoubleError
from controller.robots.xarm.double import wire

SCHEME = "double"
NOT_CONNECTED, REPLY_TIMEOUT = -1, 3


def parse_double_address(address: str) -> tuple[str, int]:
    """``double://HOST:PORT`` -> (host, port); anything else is refused with what is expected."""
    parts = urlsplit(address)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != SCHEME or not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ConfigError(f"xarm.address={address!r} is not a double's address; expected double://HOST:PORT")
    return parts.hostname, port


class _Connection:
    """One TCP connection, read only by its callers: a call sends its request and reads until its reply, taking the
    reports that come in between; a property read takes whatever reports have arrived. No reader thread: a
    hand-off between threads costs a scheduling delay per call on a busy machine, and a servo tick makes three."""

    def __init__(self, address: str, connect_timeout_s: float, reply_timeout_s: float) -> None:
        self.host, self.port = parse_double_address(address)
        self.connect_timeout_s, self.reply_timeout_s = connect_timeout_s, reply_timeout_s
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._next_id = 0
        self.report: dict[str, Any] = {}
        self.connected = False

    def open(self) -> None:
        sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock, self.connected = sock, True
        try:
            first = self._read_one(self.connect_timeout_s)
        except (OSError, XArmDoubleError):
            first = None
        if first is None or "report" not in first:
            self.close()
            raise XArmDoubleError(
                f"{self.host}:{self.port} accepted the connection but sent no report within "
                f"{self.connect_timeout_s} s: it is not an xArm double"
            )
        self.report = dict(first["report"])

    def close(self) -> None:
        sock, self._sock, self.connected = self._sock, None, False
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()

    def _read_one(self, timeout_s: float) -> dict[str, Any] | None:
        """The next message (None: the peer closed). Raises ``TimeoutError`` when none comes in ``timeout_s``."""
        assert self._sock is not None
        self._sock.settimeout(timeout_s)
        message = wire.receive(self._sock)
        if message is None:
            self.connected = False
        return message

    def _lost(self) -> None:
        self.connected = False

    def refresh(self) -> None:
        """Take the reports that have arrived (never waits for one)."""
        with self._lock:
            sock = self._sock
            if sock is None or not self.connected:
                return
            try:
                while select.select([sock], [], [], 0.0)[0]:
                    message = self._read_one(self.reply_timeout_s)
                    if message is None:
                        return
                    if "report" in message:
                        self.report = dict(message["report"])
            except (OSError, XArmDoubleError):
                self._lost()

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[bool, Any]:
        """(True, result) or (False, the SDK's code for why there is none)."""
        with self._lock:
            sock = self._sock
            if sock is None or not self.connected:
                return False, NOT_CONNECTED
            self._next_id += 1
            rid = self._next_id
            deadline = time.monotonic() + self.reply_timeout_s
            try:
                sock.sendall(wire.encode({"id": rid, "call": name, "args": list(args), "kwargs": kwargs}))
                while True:
                    message = self._read_one(max(1e-3, deadline - time.monotonic()))
                    if message is None:
                        return False, NOT_CONNECTED
                    if "report" in message:
                        self.report = dict(message["report"])
                    elif message.get("id") == rid:
                        break  # older replies (to calls that timed out) are dropped
            except TimeoutError:
                return False, REPLY_TIMEOUT
            except (OSError, XArmDoubleError):
                self._lost()
                return False, NOT_CONNECTED
        if "error" in message:
            raise XArmDoubleError(f"the double refused {name}: {message['error']}")
        return True, message.get("result")


class DoubleSdk:
    """An ``XArmSdk`` talking to ``sonospine sim xarm-double`` (address ``double://HOST:PORT``)."""

    def __init__(self, address: str, *, connect_timeout_s: float = 2.0, reply_timeout_s: float = 0.5) -> None:
        self.address = address
        self._conn = _Connection(address, connect_timeout_s, reply_timeout_s)

    # ----- connection -----

    def connect(self, port: str | None = None, **kwargs: Any) -> None:
        try:
            self._conn.open()
        except OSError as exc:
            raise Exception(f"connect {self.address} failed: {exc}") from exc  # as the SDK: a bare Exception

    def disconnect(self) -> None:
        self._conn.close()

    @property
    def connected(self) -> bool:
        return self._conn.connected

    def _code(self, name: str, *args: Any, **kwargs: Any) -> int:
        _ok, result = self._conn.call(name, *args, **kwargs)
        return int(result)

    def _pair(self, name: str, default: Any, *args: Any, **kwargs: Any) -> tuple[int, Any]:
        ok, result = self._conn.call(name, *args, **kwargs)
        if not ok:
            return int(result), default
        code, value = result
        return int(code), value

    # ----- state -----

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        return self._code("motion_enable", bool(enable))

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        return self._code("set_mode", int(mode))

    def set_state(self, state: int = 0) -> int:
        return self._code("set_state", int(state))

    def get_err_warn_code(self, show: bool = False, lang: str = "en") -> tuple[int, list[int]]:
        code, value = self._pair("get_err_warn_code", [0, 0])
        return code, [int(v) for v in value]

    def clean_error(self) -> int:
        return self._code("clean_error")

    def clean_warn(self) -> int:
        return self._code("clean_warn")

    def _prop(self, name: str, default: Any) -> Any:
        self._conn.refresh()
        return self._conn.report.get(name, default)

    @property
    def mode(self) -> int:
        return int(self._prop("mode", 0))

    @property
    def state(self) -> int:
        return int(self._prop("state", 4))

    @property
    def error_code(self) -> int:
        return int(self._prop("error_code", 0))

    @property
    def warn_code(self) -> int:
        return int(self._prop("warn_code", 0))

    # ----- motion and feedback -----

    def set_servo_angle_j(
        self,
        angles: list[float],
        speed: float | None = None,
        mvacc: float | None = None,
        mvtime: float | None = None,
        is_radian: bool | None = None,
        **kwargs: Any,
    ) -> int:
        if is_radian is not True:
            raise XArmDoubleError("DoubleSdk works in radians (the driver's is_radian=True); degrees are not carried")
        return self._code("set_servo_angle_j", [float(a) for a in angles])

    def get_servo_angle(
        self, servo_id: int | None = None, is_radian: bool | None = None, is_real: bool = False
    ) -> tuple[int, list[float]]:
        return self._pair("get_servo_angle", [0.0] * 7)

    def get_joint_states(self, is_radian: bool | None = None, num: int = 3) -> tuple[int, list[list[float]]]:
        return self._pair("get_joint_states", [[0.0] * 7 for _ in range(num)], num=num)

    def get_position(self, is_radian: bool | None = None) -> tuple[int, list[float]]:
        return self._pair("get_position", [0.0] * 6)

    # ----- protections -----

    def set_collision_sensitivity(self, value: int, wait: bool = True) -> int:
        return self._code("set_collision_sensitivity", value)

    def set_tcp_offset(
        self, offset: list[float], is_radian: bool | None = None, wait: bool = True, **kwargs: Any
    ) -> int:
        return self._code("set_tcp_offset", [float(v) for v in offset])

    def set_reduced_mode(self, on: bool) -> int:
        return self._code("set_reduced_mode", bool(on))

    def set_reduced_max_tcp_speed(self, speed: float) -> int:
        return self._code("set_reduced_max_tcp_speed", float(speed))

    def set_reduced_tcp_boundary(self, boundary: list[int]) -> int:
        return self._code("set_reduced_tcp_boundary", [int(b) for b in boundary])

    @property
    def collision_sensitivity(self) -> int:
        return int(self._prop("collision_sensitivity", 0))

    @property
    def is_reduced_mode(self) -> bool:
        return bool(self._prop("is_reduced_mode", False))

    @property
    def reduced_max_tcp_speed(self) -> float:
        return float(self._prop("reduced_max_tcp_speed", 0.0))

    @property
    def reduced_tcp_boundary(self) -> list[int]:
        return [int(b) for b in self._prop("reduced_tcp_boundary", [0] * 6)]

    # ----- the arm's own F/T sensor -----

    def set_ft_sensor_enable(self, on_off: int) -> int:
        return self._code("set_ft_sensor_enable", int(on_off))

    def set_ft_sensor_zero(self) -> int:
        return self._code("set_ft_sensor_zero")

    def get_ft_sensor_data(self, is_raw: bool = False) -> tuple[int, list[float]]:
        return self._pair("get_ft_sensor_data", [0.0] * 6, bool(is_raw))


class DoubleControl:
    """The world's hand on a double: push the probe, press the e-stop, raise an error, pull the cable, kill the
    FT300. Its own connection, so it works while a driver holds another."""

    def __init__(self, address: str) -> None:
        self._conn = _Connection(address, connect_timeout_s=2.0, reply_timeout_s=2.0)
        self._conn.open()

    def close(self) -> None:
        self._conn.close()

    def _do(self, name: str, *args: Any) -> Any:
        ok, result = self._conn.call(name, *args)
        if not ok and result == NOT_CONNECTED:  # e.g. after drop_clients, which drops this connection too
            self._conn.close()
            self._conn.open()
            ok, result = self._conn.call(name, *args)
        if not ok:
            raise XArmDoubleError(f"the double did not answer {name} (code {result})")
        return result

    def push(self, force_world_n: tuple[float, float, float]) -> None:
        self._do("double_push", [float(f) for f in force_world_n])

    def press_estop(self) -> None:
        self._do("double_press_estop")

    def release_estop(self) -> None:
        self._do("double_release_estop")

    def raise_error(self, code: int) -> None:
        self._do("double_raise_error", int(code))

    def drop_clients(self) -> None:
        self._do("double_drop_clients")

    def kill_ft300(self) -> None:
        self._do("double_kill_ft300")

    def revive_ft300(self) -> None:
        self._do("double_revive_ft300")

    def status(self) -> dict[str, Any]:
        result: dict[str, Any] = self._do("double_status")
        return result
