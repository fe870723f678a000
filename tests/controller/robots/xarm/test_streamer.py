"""``ServoStreamer``: between ticks the last target moves on along its velocity, never further than its horizon;
a failed call stops the stream and reaches the next tick. Real threads, no timed asserts (waits are bounded)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from fake_xarm_sdk import FakeClock, FakeXArmSdk

from controller.errors import XArmConnectionLost
from controller.robots.base import Action
from controller.robots.config import XArmConfig
from controller.robots.xarm import ToolMount, XArmRobot
from controller.robots.xarm.streamer import ServoStreamer
from controller.robots.xarm.wrench_source import WrenchReading

N = 6


class RecordingSdk:
    """Only what the stream calls: each target with the time it was sent."""

    def __init__(self) -> None:
        self.sent: list[tuple[float, list[float]]] = []
        self.codes: list[int] = []
        self.lock = threading.Lock()

    def set_servo_angle_j(self, angles: list[float], is_radian: bool | None = None) -> int:
        with self.lock:
            self.sent.append((time.monotonic(), list(angles)))
            return self.codes.pop(0) if self.codes else 0


def wait_for(condition, timeout_s: float = 5.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.002)
    return False


def test_between_ticks_the_target_moves_on_along_its_velocity_up_to_the_horizon() -> None:
    sdk = RecordingSdk()
    streamer = ServoStreamer(sdk, rate_hz=250.0, horizon_s=0.03)  # type: ignore[arg-type]
    q0, dq = np.array([0.1, -0.5, 0.2, 0.0, 0.5, 0.0]), np.array([0.2, 0.0, -0.1, 0.0, 0.05, 0.0])
    streamer.start()
    try:
        assert streamer.send(q0, dq) == 0
        assert wait_for(lambda: len(sdk.sent) >= 15)  # well past the 30 ms horizon on any machine
    finally:
        streamer.stop()
    t0, first = sdk.sent[0]
    np.testing.assert_allclose(first, q0)  # the tick's own target goes out unchanged
    ahead = []
    for t, target in sdk.sent[1:]:
        a = (np.asarray(target) - q0) / np.where(dq != 0, dq, np.inf)
        moved = a[dq != 0]
        assert np.allclose(moved, moved[0], atol=1e-9)  # along the commanded velocity, every joint alike
        np.testing.assert_allclose(np.asarray(target)[dq == 0], q0[dq == 0])
        assert 0.0 < moved[0] <= 0.03 + 1e-9 and moved[0] <= t - t0 + 1e-6
        ahead.append(moved[0])
    assert ahead == sorted(ahead) and ahead[-1] == pytest.approx(0.03)  # then it holds at the horizon
    count = len(sdk.sent)
    time.sleep(0.02)
    assert len(sdk.sent) == count  # stopped: nothing more is sent


def test_a_failed_stream_call_stops_the_stream_and_keeps_its_code() -> None:
    sdk = RecordingSdk()
    streamer = ServoStreamer(sdk, rate_hz=250.0, horizon_s=0.03)  # type: ignore[arg-type]
    streamer.start()
    try:
        streamer.send(np.zeros(N), np.full(N, 0.1))
        sdk.codes = [3]  # the next call times out
        assert wait_for(lambda: streamer.failure is not None)
        count = len(sdk.sent)
        time.sleep(0.03)
        assert streamer.failure == 3 and len(sdk.sent) == count
    finally:
        streamer.stop()


class _Source:
    def start(self) -> None: ...

    def stop(self) -> None: ...

    def zero(self) -> None: ...

    def read(self) -> WrenchReading:
        return WrenchReading(np.zeros(6), 1)


def test_a_stream_failure_reaches_the_next_tick_as_the_codes_state() -> None:
    clock = FakeClock()
    sdk = FakeXArmSdk(clock=clock)
    robot = XArmRobot(
        XArmConfig(stream_rate_hz=250.0), sdk=sdk, wrench_source=_Source(), mount=ToolMount(mass_kg=0.0),  # type: ignore[arg-type]
        clock=clock, sleep=clock.sleep,
    )  # fmt: skip
    robot.connect()
    try:
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.full(N, 1.0)))
        sdk.fail_next("set_servo_angle_j", 3)  # the stream's next call: reply timeout
        assert wait_for(lambda: robot._streamer is not None and robot._streamer.failure is not None)
        robot.get_observation()
        with pytest.raises(XArmConnectionLost, match="between ticks"):
            robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.zeros(N)))
    finally:
        robot.disconnect()
