"""The xArm driver and the FT300 driver against the hardware double, a process of its own (``sim xarm-double``).

Everything crosses a real boundary: the SDK's calls go over TCP to the double, which moves the PyBullet arm in
real time; the F/T comes back as FT300 frames on a pseudo-terminal the FT300 driver opens as a serial port.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator

import numpy as np
import pytest
from double_process import DoubleProcess, start_double

from controller.errors import ConfigError, XArmConnectFailed, XArmConnectionLost, XArmFaulted
from controller.robots import Action, Observation, XArmConfig
from controller.robots.xarm import XArmRobot, XArmState, load_sdk
from controller.robots.xarm.double.client import DoubleControl, DoubleSdk, parse_double_address

# The empty table's arm starts with its probe tip near (0.40, 0, 0.44) m; a box around it [mm].
BOUNDARY_MM = (700, 100, 400, -400, 900, 100)


@pytest.fixture(scope="module")
def double() -> Iterator[DoubleProcess]:
    process = start_double("--ft-pty")
    yield process
    process.stop()


@pytest.fixture
def control(double: DoubleProcess) -> Iterator[DoubleControl]:
    hand = DoubleControl(double.address)
    yield hand
    # Leave the box as a person would: e-stop released, no push, errors cleared.
    hand.push((0.0, 0.0, 0.0))
    hand.release_estop()
    hand.revive_ft300()
    sdk = DoubleSdk(double.address)
    sdk.connect()
    sdk.clean_error()
    sdk.disconnect()
    hand.close()


def config(double: DoubleProcess, zero_wrench_at_connect: bool = False) -> XArmConfig:
    return XArmConfig(
        address=double.address,
        zero_wrench_at_connect=zero_wrench_at_connect,
        ft300_port=double.ft300_port,
        tcp_offset_mm_rad=double.tcp_offset_mm_rad,
        reduced_tcp_boundary_mm=BOUNDARY_MM,
    )


@pytest.fixture
def robot(double: DoubleProcess, control: DoubleControl) -> Iterator[XArmRobot]:
    arm = XArmRobot(config(double), mount=double.tool_mount())
    arm.connect()
    yield arm
    arm.disconnect()


def stream(robot: XArmRobot, ddq_rad_s2: np.ndarray, duration_s: float) -> None:
    """Send one servo step per control period, in real time (the way the worker ticks)."""
    period = robot.control_period_s
    start = time.monotonic()
    for k in range(round(duration_s / period)):
        wait = start + k * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(6), ddq_rad_s2=ddq_rad_s2))


def observe(robot: XArmRobot, duration_s: float) -> list[Observation]:
    """Observations every 10 ms for ``duration_s`` (the arm holding)."""
    samples = []
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        samples.append(robot.get_observation())
        time.sleep(0.01)
    return samples


def test_servo_motion_moves_the_simulated_arm_and_reads_back(robot: XArmRobot, control: DoubleControl) -> None:
    assert robot.state is XArmState.STREAMING
    q0 = robot.get_observation().q_rad.copy()
    up, down = np.array([2.0, 0, 0, 0, 0, 0]), np.array([-2.0, 0, 0, 0, 0, 0])
    stream(robot, up, 0.2)  # accelerate to 0.4 rad/s, brake to rest: 0.08 rad on joint 1
    stream(robot, down, 0.2)
    stream(robot, np.zeros(6), 0.3)
    obs = robot.get_observation()
    moved = obs.q_rad - q0
    assert moved[0] == pytest.approx(0.08, abs=0.01)  # the integrated targets, as executed by the box
    np.testing.assert_allclose(moved[1:], 0.0, atol=0.005)  # the other joints held against gravity
    assert abs(obs.dq_rad_s[0]) < 0.05
    # The pose the driver reads is the simulated arm's TCP (the probe tip), as the double's world has it.
    truth = control.status()["tcp_pose"]
    np.testing.assert_allclose(obs.T_world_probe[:3, 3] * 1e3, truth[:3], atol=2.0)


def test_ft300_on_the_pty_reads_the_contact_force(robot: XArmRobot, control: DoubleControl) -> None:
    observe(robot, 0.3)  # the FT300 driver reads the stream while polled: zeroing needs 20 fresh frames
    robot.zero_wrench()  # free air: the probe's weight and the sensor's offset are the bias
    assert np.linalg.norm(robot.get_observation().force_world_n) < 0.3
    control.push((0.0, 0.0, 6.0))  # the patient's back pushing the probe up with 6 N
    observe(robot, 0.3)
    forces = [obs.force_world_n for obs in observe(robot, 0.2)]
    # Through the physics (the sensor joint's reaction), the FT300's counts, the pty and the driver's
    # gravity compensation: the push comes back within the sensor's noise and its 0.01 N counts.
    np.testing.assert_allclose(np.mean(forces, axis=0), [0.0, 0.0, 6.0], atol=0.15)
    sensor = robot._wrench_source.sensor  # type: ignore[union-attr]
    health = sensor.health()
    assert health.frames > 50 and health.crc_errors == 0 and not health.stale


def test_zeroing_at_connect_leaves_no_offset(double: DoubleProcess, control: DoubleControl) -> None:
    """A scan checks the wrench is ~0 before it moves; the FT300's offset (2.8 N here) and the probe's weight are
    taken out at the end of connect when the record asks for it."""
    arm = XArmRobot(config(double, zero_wrench_at_connect=True), mount=double.tool_mount())
    arm.connect()
    try:
        forces = [obs.force_world_n for obs in observe(arm, 0.2)]
        assert np.linalg.norm(np.mean(forces, axis=0)) < 0.1
    finally:
        arm.disconnect()
    raw = XArmRobot(config(double), mount=double.tool_mount())
    raw.connect()
    try:  # without zeroing the offset shows: the test above could fail
        assert np.linalg.norm(np.mean([o.force_world_n for o in observe(raw, 0.2)], axis=0)) > 1.0
    finally:
        raw.disconnect()


def test_box_codes_for_bad_mode_and_joint_limit(double: DoubleProcess, control: DoubleControl) -> None:
    sdk = DoubleSdk(double.address)
    sdk.connect()
    try:
        assert sdk.motion_enable(True) == 0
        assert sdk.set_mode(0) == 0 and sdk.set_state(0) == 0
        code, q = sdk.get_servo_angle(is_radian=True)
        assert code == 0 and len(q) == 7
        assert sdk.set_servo_angle_j(q[:6], is_radian=True) == 9  # position mode: not ready for servo targets
        assert sdk.set_mode(1) == 0 and sdk.set_state(0) == 0
        assert sdk.set_servo_angle_j(q[:6], is_radian=True) == 0
        beyond = list(q[:6])
        beyond[2] = 0.5  # joint 3 allows -3.93..0.19 rad
        assert sdk.set_servo_angle_j(beyond, is_radian=True) == -8
        jump = list(q[:6])
        jump[0] += 2.0  # 2 rad since the last target (however slow this machine): beyond 180 °/s
        assert sdk.set_servo_angle_j(jump, is_radian=True) == 1
        assert sdk.get_err_warn_code() == (0, [24, 0])
        assert sdk.set_mode(7) == 12
    finally:
        sdk.disconnect()


def test_estop_faults_the_driver_until_released_and_reset(robot: XArmRobot, control: DoubleControl) -> None:
    control.press_estop()
    with pytest.raises(XArmFaulted, match="emergency_stop"):
        stream(robot, np.zeros(6), 0.05)
    assert robot.state is XArmState.EMERGENCY_STOP
    with pytest.raises(XArmFaulted, match="still present"):
        robot.reset_fault(by="test technician")  # the button is still pressed
    control.release_estop()
    robot.reset_fault(by="test technician")
    assert robot.state is XArmState.STREAMING
    stream(robot, np.zeros(6), 0.05)


@pytest.mark.parametrize(
    ("code", "state"),
    [(31, XArmState.PROTECTIVE_STOP), (23, XArmState.PROTECTIVE_STOP), (11, XArmState.SERVO_FAULT)],
)
def test_controller_errors_fault_the_driver(
    robot: XArmRobot, control: DoubleControl, code: int, state: XArmState
) -> None:
    """Collision (abnormal current), joint limit, a servo motor: the box stops the arm and the driver refuses."""
    control.raise_error(code)
    with pytest.raises(XArmFaulted, match=f"code {code}"):
        stream(robot, np.zeros(6), 0.05)
    assert robot.state is state
    robot.reset_fault(by="test technician")  # cleared on the box, so the driver may stream again
    stream(robot, np.zeros(6), 0.05)


def test_dead_ft300_goes_stale(robot: XArmRobot, control: DoubleControl) -> None:
    """The FT300 stops sending: the wrench's sample counter stops (what the safety layer's staleness rule
    watches) and the driver's health check says stale."""
    before = robot.get_observation().wrench_seq
    observe(robot, 0.1)
    assert robot.get_observation().wrench_seq > before
    control.kill_ft300()
    time.sleep(0.1)
    robot.get_observation()  # takes what was still on the line
    frozen = robot.get_observation().wrench_seq
    observe(robot, 0.2)
    assert robot.get_observation().wrench_seq == frozen
    assert robot._wrench_source.sensor.health().stale  # type: ignore[union-attr]


def test_lost_connection(robot: XArmRobot, control: DoubleControl) -> None:
    control.drop_clients()
    time.sleep(0.1)
    with pytest.raises(XArmConnectionLost):
        robot.get_observation()
    assert robot.state is XArmState.CONNECTION_LOST


def test_addresses() -> None:
    assert isinstance(load_sdk("double://127.0.0.1:18333"), DoubleSdk)
    assert parse_double_address("double://localhost:5") == ("localhost", 5)
    for bad in ("double://localhost", "tcp://localhost:5", "double://:5"):
        with pytest.raises(ConfigError, match="double://HOST:PORT"):
            parse_double_address(bad)
    arm = XArmRobot(XArmConfig(address="double://127.0.0.1:1"))  # nothing listens on port 1
    with pytest.raises(XArmConnectFailed, match=re.escape("double://127.0.0.1:1")):
        arm.connect()
