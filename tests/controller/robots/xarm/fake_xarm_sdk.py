"""A stand-in for ``xarm.wrapper.XArmAPI`` (1.18.4) — tests only, the hardware is not here.

It reproduces what the driver depends on: the return codes (including the SDK's own rewriting of codes 1/2/9
to 0 for state and query calls, and to 9 for a move while not ready), the lag of the properties behind the
commands (they come from the report stream), per-call latency, and dropped connections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

NOT_CONNECTED = -1
OUT_OF_RANGE = -8
HAS_ERROR, HAS_WARN, NOT_READY = 1, 2, 9


class FakeClock:
    def __init__(self, t0: float = 1000.0) -> None:
        self.t = t0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += max(0.0, s)


@dataclass
class _Lagged:
    """A property value as the report stream shows it: the new value appears ``lag_s`` after it was set."""

    shown: Any
    pending: Any = None
    since: float = math.inf

    def set(self, value: Any, now: float) -> None:
        self.pending, self.since = value, now

    def get(self, now: float, lag_s: float) -> Any:
        if self.pending is not None and now >= self.since + lag_s:
            self.shown, self.pending, self.since = self.pending, None, math.inf
        return self.shown


@dataclass
class FakeXArmSdk:
    clock: FakeClock = field(default_factory=FakeClock)
    latency_s: float = 0.0008  # one TCP round trip to the controller
    report_lag_s: float = 0.1  # the report stream runs at ~10 Hz
    reachable: bool = True
    joint_limit_rad: float = 2 * math.pi
    # Misbehaving firmware, to show the read-back refuses it:
    tcp_speed_ceiling_mm_s: float = math.inf
    ignores_reduced_mode: bool = False
    ignores_collision_sensitivity: bool = False

    def __post_init__(self) -> None:
        self.connected = False
        self.mode, self.state = 0, 4
        self.error_code, self.warn_code = 0, 0
        self.sticky_error = False  # e.g. the e-stop button is still pressed
        self.enabled = False
        self.q = [0.0, -0.5, -0.5, 0.0, 0.5, 0.0, 0.0]
        self.dq = [0.0] * 7
        self.sent: list[list[float]] = []
        self.calls: list[str] = []
        self.fail: dict[str, list[int]] = {}
        self.ft_data = [0.0] * 6
        self.ft_enabled = 0
        self._collision = _Lagged(0)
        self._reduced = _Lagged(False)
        self._speed = _Lagged(0.0)
        self._boundary = _Lagged([9999, -9999, 9999, -9999, 9999, -9999])
        self.tcp_offset: list[float] = [0.0] * 6

    # ----- test controls -----

    def fail_next(self, call: str, code: int) -> None:
        self.fail.setdefault(call, []).append(code)

    def raise_error(self, code: int, sticky: bool = False) -> None:
        self.error_code, self.state, self.sticky_error = code, 4, sticky

    def raise_warning(self, code: int) -> None:
        self.warn_code = code

    def drop(self) -> None:
        """The cable is pulled: every call now answers as the SDK does when not connected."""
        self.connected = False

    def hand_move(self, dq_rad: list[float]) -> None:
        assert self.mode == 2, "the arm moves by hand only in manual mode"
        self.q = [a + b for a, b in zip(self.q, [*dq_rad, 0.0], strict=False)]

    # ----- plumbing -----

    def _enter(self, name: str) -> int | None:
        """Latency, then the answer a disconnected or failing SDK gives; None means carry on."""
        self.calls.append(name)
        self.clock.t += self.latency_s
        if self.fail.get(name):
            return self.fail[name].pop(0)
        if not self.connected:
            return NOT_CONNECTED
        return None

    def _raw_code(self) -> int:
        return HAS_ERROR if self.error_code else HAS_WARN if self.warn_code else 0

    # ----- connection -----

    def connect(self, port: str | None = None, **kwargs: Any) -> None:
        self.calls.append("connect")
        if not self.reachable:
            raise Exception("connect socket failed")
        self.connected = True

    def disconnect(self) -> None:
        self.calls.append("disconnect")
        self.connected = False

    # ----- state (the SDK rewrites 1/2/9 to 0 for these) -----

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        if (early := self._enter("motion_enable")) is not None:
            return early
        self.enabled = enable
        return 0

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        if (early := self._enter("set_mode")) is not None:
            return early
        self.mode = mode
        return 0

    def set_state(self, state: int = 0) -> int:
        if (early := self._enter("set_state")) is not None:
            return early
        if not self.error_code:
            self.state = 1 if state == 0 else state
        return 0

    def get_err_warn_code(self, show: bool = False, lang: str = "en") -> tuple[int, list[int]]:
        if (early := self._enter("get_err_warn_code")) is not None:
            return early, [0, 0]
        return 0, [self.error_code, self.warn_code]

    def clean_error(self) -> int:
        if (early := self._enter("clean_error")) is not None:
            return early
        if not self.sticky_error:
            self.error_code = 0
        return 0

    def clean_warn(self) -> int:
        if (early := self._enter("clean_warn")) is not None:
            return early
        self.warn_code = 0
        return 0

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
        if (early := self._enter("set_servo_angle_j")) is not None:
            return early
        assert is_radian is True
        if any(abs(a) > self.joint_limit_rad for a in angles):
            return OUT_OF_RANGE
        code = self._raw_code()
        if code == HAS_ERROR:
            return HAS_ERROR
        if self.mode != 1 or self.state not in (0, 1) or not self.enabled:
            return NOT_READY
        prev = self.q
        self.q = [*angles[:6], 0.0]
        self.dq = [(a - b) / 0.005 for a, b in zip(self.q, prev, strict=True)]
        self.sent.append(list(angles))
        return 0

    def get_servo_angle(
        self, servo_id: int | None = None, is_radian: bool | None = None, is_real: bool = False
    ) -> tuple[int, list[float]]:
        if (early := self._enter("get_servo_angle")) is not None:
            return early, [0.0] * 7
        return 0, list(self.q)

    def get_joint_states(self, is_radian: bool | None = None, num: int = 3) -> tuple[int, list[list[float]]]:
        if (early := self._enter("get_joint_states")) is not None:
            return early, [[0.0] * 7, [0.0] * 7]
        assert is_radian is True
        return 0, [list(self.q), list(self.dq), [0.0] * 7][:num]

    def get_position(self, is_radian: bool | None = None) -> tuple[int, list[float]]:
        if (early := self._enter("get_position")) is not None:
            return early, [0.0] * 6
        # Probe axis along world +x (pitch 90°), the tip moving along y with joint 1.
        return 0, [600.0, 100.0 * self.q[0], 600.0, 0.0, math.pi / 2, 0.0]

    # ----- protections (raw codes: 1/2 pass through) -----

    def set_collision_sensitivity(self, value: int, wait: bool = True) -> int:
        if (early := self._enter("set_collision_sensitivity")) is not None:
            return early
        assert isinstance(value, int) and 0 <= value <= 5
        if not self.ignores_collision_sensitivity:
            self._collision.set(value, self.clock.t)
        return self._raw_code()

    def set_tcp_offset(
        self, offset: list[float], is_radian: bool | None = None, wait: bool = True, **kwargs: Any
    ) -> int:
        if (early := self._enter("set_tcp_offset")) is not None:
            return early
        self.tcp_offset = list(offset)
        return 0

    def set_reduced_mode(self, on: bool) -> int:
        if (early := self._enter("set_reduced_mode")) is not None:
            return early
        if not self.ignores_reduced_mode:
            self._reduced.set(bool(on), self.clock.t)
        return self._raw_code()

    def set_reduced_max_tcp_speed(self, speed: float) -> int:
        if (early := self._enter("set_reduced_max_tcp_speed")) is not None:
            return early
        self._speed.set(min(float(speed), self.tcp_speed_ceiling_mm_s), self.clock.t)
        return self._raw_code()

    def set_reduced_tcp_boundary(self, boundary: list[int]) -> int:
        if (early := self._enter("set_reduced_tcp_boundary")) is not None:
            return early
        self._boundary.set([int(b) for b in boundary], self.clock.t)
        return self._raw_code()

    @property
    def collision_sensitivity(self) -> int:
        return int(self._collision.get(self.clock.t, self.report_lag_s))

    @property
    def is_reduced_mode(self) -> bool:
        return bool(self._reduced.get(self.clock.t, self.report_lag_s))

    @property
    def reduced_max_tcp_speed(self) -> float:
        return float(self._speed.get(self.clock.t, self.report_lag_s))

    @property
    def reduced_tcp_boundary(self) -> list[int]:
        return list(self._boundary.get(self.clock.t, self.report_lag_s))

    # ----- the arm's F/T sensor -----

    def set_ft_sensor_enable(self, on_off: int) -> int:
        if (early := self._enter("set_ft_sensor_enable")) is not None:
            return early
        self.ft_enabled = on_off
        return 0

    def set_ft_sensor_zero(self) -> int:
        if (early := self._enter("set_ft_sensor_zero")) is not None:
            return early
        return 0

    def get_ft_sensor_data(self, is_raw: bool = False) -> tuple[int, list[float]]:
        if (early := self._enter("get_ft_sensor_data")) is not None:
            return early, [0.0] * 6
        return 0, list(self.ft_data)
