"""The double's controller box stepped by hand (no wall clock): the servo cycle, the feedback latency, the
position loop, and the box's own errors, deterministic whatever the machine's load."""

from __future__ import annotations

from collections.abc import Iterator
from typing import cast

import numpy as np
import pytest

from controller.robots.config import SimConfig
from controller.robots.sim import SimRobot
from controller.world.xarm_double.box import BoxConfig, ControllerBox


@pytest.fixture
def box() -> Iterator[ControllerBox]:
    config = BoxConfig()
    controller = ControllerBox(SimRobot(SimConfig(dt_s=config.physics_dt_s)), config)
    controller.start()
    assert controller.motion_enable(True) == 0
    assert controller.set_mode(1) == 0 and controller.set_state(0) == 0
    yield controller
    controller.robot.disconnect()


def steps(box: ControllerBox, n: int) -> None:
    for _ in range(n):
        box.step()


def reported_q(box: ControllerBox) -> np.ndarray:
    code, states = box.get_joint_states(num=3)
    q = cast(list[float], cast(list[object], states)[0])
    assert code == 0 and len(q) == 7 and q[6] == 0.0
    return np.asarray(q[:6])


def test_targets_are_tracked_and_read_back_late(box: ControllerBox) -> None:
    steps(box, 4)
    q0 = reported_q(box)
    target = q0 + np.array([0, 0, 0, 0, 0, 0.004])
    assert box.set_servo_angle_j(target.tolist()) == 0
    steps(box, 4)  # two servo cycles: the target is latched at the first and the arm is on its way
    true_q = box._obs.q_rad
    assert true_q[5] - q0[5] > 0.0005  # moving
    assert reported_q(box)[5] < true_q[5]  # the answer is a sample 4 ms old: behind the arm
    steps(box, 50)  # 100 ms: the 20 Hz position loop has settled
    np.testing.assert_allclose(reported_q(box), target, atol=2e-4)
    np.testing.assert_allclose(box._obs.dq_rad_s, 0.0, atol=2e-3)


def test_the_arm_holds_against_gravity_when_stopped(box: ControllerBox) -> None:
    steps(box, 2)
    q0 = reported_q(box)
    box.double_raise_error(31)  # a collision: state 4, the arm holds where it is
    assert box.set_servo_angle_j((q0 + 0.01).tolist()) == 1
    steps(box, 250)  # half a second
    np.testing.assert_allclose(reported_q(box), q0, atol=1e-3)
    assert box.report()["state"] == 4 and box.report()["error_code"] == 31


def test_a_jump_beyond_the_joint_speed_limit_stops_the_arm(box: ControllerBox) -> None:
    steps(box, 2)
    q0 = reported_q(box)
    assert box.set_servo_angle_j((q0 + np.array([0.001, 0, 0, 0, 0, 0])).tolist()) == 0
    steps(box, 2)
    # 0.02 rad 4 ms after the last target: 5 rad/s, beyond the xArm 6's 180 °/s.
    assert box.set_servo_angle_j((q0 + np.array([0.02, 0, 0, 0, 0, 0])).tolist()) == 1
    assert box.get_err_warn_code() == [0, [24, 0]]


def test_the_tcp_leaving_the_reduced_boundary_stops_the_arm(box: ControllerBox) -> None:
    steps(box, 2)
    x, y, z = box.get_position()[1][:3]  # type: ignore[index]
    assert box.set_reduced_tcp_boundary([round(x) + 100, round(x) - 100, round(y) + 100, round(y) - 100,
                                         round(z) + 100, round(z) - 100]) == 0  # fmt: skip
    assert box.set_reduced_mode(True) == 0
    steps(box, 4)
    assert box.report()["error_code"] == 0
    assert box.set_reduced_tcp_boundary([round(x) + 100, round(x) + 50, round(y) + 100, round(y) - 100,
                                         round(z) + 100, round(z) - 100]) == 0  # fmt: skip
    steps(box, 4)  # the next servo cycle's check finds the TCP outside
    assert box.report()["error_code"] == 35 and box.report()["state"] == 4


def _free_air_force_swing_n(box: ControllerBox, target_every_steps: int) -> tuple[float, float]:
    """Joint 2 driven at 0.06 rad/s for 0.5 s by targets every ``target_every_steps`` physics steps: the largest
    change of the F/T reading (no contact: the probe's inertia only) and the spread of the joint's velocity."""
    dt = box.config.physics_dt_s
    steps(box, 10)
    f0 = np.asarray(box._wrench_sensor[:3]).copy()
    q0 = box._obs.q_rad.copy()
    swing, dq = 0.0, []
    for k in range(250):
        if k % target_every_steps == 0:
            assert box.set_servo_angle_j((q0 + np.array([0, 0.06 * k * dt, 0, 0, 0, 0])).tolist()) == 0
        box.step()
        if k >= 50:  # past the start-up transient
            swing = max(swing, float(np.linalg.norm(np.asarray(box._wrench_sensor[:3]) - f0)))
            dq.append(box._obs.dq_rad_s[1])
    return swing, float(np.std(dq))


def test_targets_sparser_than_the_servo_cycle_move_the_arm_in_bursts_the_ft_sensor_feels(box: ControllerBox) -> None:
    """The box executes each target within one 4 ms cycle and holds: at 100 Hz the arm moves in bursts whose
    inertia the F/T sensor reads as newtons in free air (what the safety monitor counts as contact), at one
    target per cycle (what ``ServoStreamer`` sends between ticks) it moves smoothly."""
    sparse_n, sparse_dq = _free_air_force_swing_n(box, 5)  # 100 Hz
    every_cycle = ControllerBox(SimRobot(SimConfig(dt_s=box.config.physics_dt_s)), box.config)
    every_cycle.start()
    every_cycle.motion_enable(True)
    every_cycle.set_mode(1)
    every_cycle.set_state(0)
    try:
        smooth_n, smooth_dq = _free_air_force_swing_n(every_cycle, 2)  # 250 Hz
    finally:
        every_cycle.robot.disconnect()
    assert sparse_n > 2.0 and sparse_dq > 0.02  # measured 6.2 N, 0.043 rad/s
    assert smooth_n < 0.3 and smooth_dq < 1e-3  # measured 0.09 N, 1e-6 rad/s
