from __future__ import annotations

import importlib.util
import math
from collections.abc import Iterator

import numpy as np
import pytest
from fake_xarm_sdk import FakeClock, FakeXArmSdk

from controller.errors import (
    ConfigError,
    RobotNotConnected,
    XArmCommandFailed,
    XArmConnectFailed,
    XArmConnectionLost,
    XArmError,
    XArmFaulted,
    XArmProtectionMismatch,
    XArmSdkMissing,
)
from controller.robots import Action, RobotConfig, XArmConfig, make_robot
from controller.robots.xarm import (
    ToolMount,
    WrenchReading,
    XArmFtWrenchSource,
    XArmRobot,
    XArmState,
    load_sdk,
    pose_to_matrix,
)
from controller.robots.xarm.codes import CONTROLLER_ERRORS, CONTROLLER_WARNINGS
from controller.robots.xarm.wrench_source import XARM_FT_PERIOD_S

N = 6


class FakeWrenchSource:
    """Hands out whatever sensor-frame wrench the test sets; ``seq`` rises when the test says a sample arrived."""

    def __init__(self) -> None:
        self.wrench = np.zeros(6)
        self.seq = 0
        self.started = self.stopped = False
        self.zeroed = 0
        self.period_s = 0.008  # a 125 Hz sensor

    def start(self) -> None:
        self.started = True

    def read(self) -> WrenchReading:
        return WrenchReading(self.wrench.copy(), self.seq)

    def zero(self) -> None:
        self.zeroed += 1

    def stop(self) -> None:
        self.stopped = True


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def sdk(clock: FakeClock) -> FakeXArmSdk:
    return FakeXArmSdk(clock=clock)


@pytest.fixture
def source() -> FakeWrenchSource:
    return FakeWrenchSource()


def make(sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock, **config: object) -> XArmRobot:
    return XArmRobot(
        # The fake SDK is driven by the test's clock: no stream thread (the ticks' own targets only).
        XArmConfig(**{"stream_rate_hz": 0.0, **config}),  # type: ignore[arg-type]
        sdk=sdk,
        wrench_source=source,
        mount=ToolMount(mass_kg=0.0),
        clock=clock,
        sleep=clock.sleep,
    )


@pytest.fixture
def robot(sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock) -> XArmRobot:
    r = make(sdk, source, clock)
    r.connect()
    return r


ZERO_ACTION = Action(tau_nm=np.zeros(N), ddq_rad_s2=np.zeros(N))


# ----- connect -----


def test_connect_sets_and_reads_back_the_arms_protections(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    c = robot.config
    assert robot.state is XArmState.STREAMING and robot.is_connected
    assert sdk.mode == 1 and sdk.enabled
    assert sdk.collision_sensitivity == c.collision_sensitivity
    assert sdk.is_reduced_mode and sdk.reduced_max_tcp_speed == c.reduced_max_tcp_speed_mm_s
    assert sdk.reduced_tcp_boundary == list(c.reduced_tcp_boundary_mm)
    assert sdk.tcp_offset == list(c.tcp_offset_mm_rad)
    # Reduced mode is switched on after its limits, or the limits would not take effect.
    assert sdk.calls.index("set_reduced_mode") > sdk.calls.index("set_reduced_tcp_boundary")
    assert sdk.calls.index("set_reduced_mode") > sdk.calls.index("set_reduced_max_tcp_speed")
    # Servo mode only after the protections read back.
    assert sdk.calls.index("set_mode", sdk.calls.index("set_reduced_mode")) > 0


@pytest.mark.parametrize(
    ("misbehaviour", "named"),
    [
        ({"tcp_speed_ceiling_mm_s": 30.0}, "reduced_max_tcp_speed"),
        ({"ignores_reduced_mode": True}, "reduced mode"),
        ({"ignores_collision_sensitivity": True}, "collision_sensitivity"),
        ({"report_lag_s": 5.0}, "collision_sensitivity"),  # never shows within the 1 s read-back timeout
    ],
)
def test_connect_refuses_to_run_when_protections_do_not_read_back(
    clock: FakeClock, source: FakeWrenchSource, misbehaviour: dict[str, object], named: str
) -> None:
    sdk = FakeXArmSdk(clock=clock, **misbehaviour)  # type: ignore[arg-type]
    robot = make(sdk, source, clock)
    with pytest.raises(XArmProtectionMismatch, match=named):
        robot.connect()
    assert robot.state is XArmState.DISCONNECTED and not sdk.connected
    assert "set_servo_angle_j" not in sdk.calls and sdk.mode != 1


def test_read_back_waits_for_the_report_stream(sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock) -> None:
    # The properties lag 0.1 s behind the commands: the driver polls them instead of failing at once.
    robot = make(sdk, source, clock)
    t0 = clock.t
    robot.connect()
    assert robot.state is XArmState.STREAMING
    assert clock.t - t0 >= sdk.report_lag_s


def test_connect_fails_clearly_when_the_arm_is_unreachable(clock: FakeClock, source: FakeWrenchSource) -> None:
    robot = make(FakeXArmSdk(clock=clock, reachable=False), source, clock, address="10.0.0.9")
    with pytest.raises(XArmConnectFailed, match=r"10\.0\.0\.9"):
        robot.connect()


def test_connect_refuses_an_arm_with_an_uncleared_error(
    sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock
) -> None:
    sdk.raise_error(2)
    robot = make(sdk, source, clock)
    with pytest.raises(XArmFaulted, match="emergency_stop: code 2"):
        robot.connect()
    assert robot.state is XArmState.EMERGENCY_STOP


def test_the_sdk_is_optional_and_the_factory_builds_without_it() -> None:
    robot = make_robot(RobotConfig(kind="xarm"))
    assert isinstance(robot, XArmRobot) and not robot.is_connected
    if importlib.util.find_spec("xarm") is None:
        with pytest.raises(XArmSdkMissing, match=r"pip install '\.\[xarm\]'"):
            load_sdk("192.168.1.185")


@pytest.mark.parametrize(
    "bad",
    [
        {"servo_rate_hz": 300.0},
        {"servo_rate_hz": 50.0},
        {"stream_rate_hz": 300.0},
        {"stream_rate_hz": 50.0},
        {"collision_sensitivity": 0},
        {"reduced_max_tcp_speed_mm_s": 0.0},
        {"reduced_tcp_boundary_mm": (200, 600, 300, -300, 1000, 200)},
    ],
)
def test_config_refuses_values_the_arm_or_safety_does_not_allow(bad: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        XArmConfig(**bad)  # type: ignore[arg-type]


# ----- streaming -----


def paced(clock: FakeClock, period_s: float, ticks: int) -> Iterator[int]:
    """A worker ticking on time: tick k starts at t0 + k period (the targets advance by the time that passed)."""
    t0 = clock.t
    for k in range(ticks):
        clock.t = max(clock.t, t0 + k * period_s)
        yield k


def test_accelerations_are_integrated_into_streamed_joint_targets(
    robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock
) -> None:
    dt = 1.0 / robot.config.servo_rate_hz
    q0 = np.array(sdk.q[:N])
    ddq = np.array([1.0, -2.0, 0.5, 0.0, 3.0, -1.0])
    for _ in paced(clock, dt, 10):
        robot.get_observation()
        sent = robot.send_action(Action(tau_nm=np.ones(N), ddq_rad_s2=ddq))
    # Semi-implicit Euler: after k steps, q = q0 + ddq dt² k(k+1)/2.
    np.testing.assert_allclose(sdk.sent[-1][:N], q0 + ddq * dt**2 * 55, atol=1e-12)
    np.testing.assert_allclose(sent.ddq_rad_s2, ddq, atol=1e-9)
    np.testing.assert_array_equal(sent.tau_nm, np.zeros(N))  # the xArm takes no torques


def test_streaming_clamps_acceleration_and_speed(robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock) -> None:
    c = robot.config
    dt = 1.0 / c.servo_rate_hz
    huge = np.full(N, 1e3)
    previous = np.array(sdk.q[:N])
    speeds = []
    for _ in paced(clock, dt, 100):  # 0.5 s: full speed is reached, no joint reaches its limit
        robot.get_observation()
        sent = robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=huge))
        assert np.all(np.abs(sent.ddq_rad_s2) <= c.max_joint_acc_rad_s2 + 1e-9)
        target = np.array(sdk.sent[-1][:N])
        speeds.append(np.max(np.abs(target - previous)) / dt)
        previous = target
    assert max(speeds) == pytest.approx(c.max_joint_speed_rad_s)


def test_targets_slow_down_ahead_of_a_joint_limit(robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock) -> None:
    c = robot.config
    dt = 1.0 / c.servo_rate_hz
    push = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])  # joint 3 towards its upper limit, 0.192 rad
    targets = []
    for _ in paced(clock, dt, 400):
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=push))
        targets.append(sdk.sent[-1][2])
    q3 = np.array(targets)
    assert q3.max() <= 0.191986 + 1e-12 and q3[-1] == pytest.approx(0.191986, abs=1e-3)
    decel = -np.diff(np.diff(q3)) / dt**2
    assert decel.max() <= 2.0 * c.max_joint_acc_rad_s2  # a braking ramp, not a wall


def test_a_nan_acceleration_brakes_instead_of_jumping(robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock) -> None:
    for _ in paced(clock, robot.control_period_s, 20):
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.full(N, 2.0)))
    before = np.array(sdk.sent[-1][:N])
    robot.get_observation()
    sent = robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.full(N, np.nan)))
    assert np.all(np.isfinite(sdk.sent[-1])) and np.all(sent.ddq_rad_s2 <= 0)
    assert np.all(np.abs(np.array(sdk.sent[-1][:N]) - before) < 0.01)


def test_targets_stay_near_the_measured_joints_when_the_arm_is_held(
    robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock
) -> None:
    robot.get_observation()
    held_at = np.array(sdk.q[:N])
    for _ in paced(clock, robot.control_period_s, 100):
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.full(N, 5.0)))
        sdk.q = [*held_at, 0.0]  # the arm does not follow
        robot.get_observation()
    lag = np.array(sdk.sent[-1][:N]) - held_at
    assert np.all(lag <= robot.config.max_tracking_error_rad + 1e-12)


def test_observation_reads_joints_tip_pose_and_world_wrench(
    robot: XArmRobot, sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock
) -> None:
    source.wrench = np.array([0.0, 0.0, -12.0, 0.0, 0.0, 0.0])  # the surface pushes back along the probe axis
    source.seq = 7
    obs = robot.get_observation()
    np.testing.assert_allclose(obs.q_rad, sdk.q[:N])
    np.testing.assert_allclose(obs.p_world_probe_m, [0.6, 0.0, 0.6])
    np.testing.assert_allclose(obs.R_world_probe[:, 2], [1.0, 0.0, 0.0], atol=1e-12)  # probe axis along world +x
    np.testing.assert_allclose(obs.force_world_n, [-12.0, 0.0, 0.0], atol=1e-12)
    assert obs.pressing_force_n == pytest.approx(12.0)
    assert obs.wrench_seq == 7 and obs.time_s == clock.t


def test_probe_weight_is_compensated_from_the_zeroing_pose(
    sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock
) -> None:
    mount = ToolMount(mass_kg=0.4, com_sensor_m=np.array([0.0, 0.01, 0.06]), p_probe_sensor_m=np.array([0, 0, -0.15]))
    robot = XArmRobot(XArmConfig(), sdk=sdk, wrench_source=source, mount=mount, clock=clock, sleep=clock.sleep)
    robot.connect()
    R_zero = robot.get_observation().R_world_probe
    g_zero = mount.gravity_wrench_sensor(R_zero)
    robot.zero_wrench()  # the sensor's bias now holds the probe's weight in this pose
    # Tilt the probe 30° about world y; the weight then loads the sensor differently.
    pose = [600.0, 0.0, 600.0, 0.0, math.pi / 2 - math.radians(30), 0.0]
    sdk.get_position = lambda is_radian=None: (0, pose)  # type: ignore[method-assign]
    R_tilted = pose_to_matrix(pose)[:3, :3]
    source.wrench = mount.gravity_wrench_sensor(R_tilted) - g_zero  # what a zeroed sensor reads, nothing touching
    obs = robot.get_observation()
    np.testing.assert_allclose(obs.wrench_world, np.zeros(6), atol=1e-12)
    # Uncompensated, the same reading would look like a contact force of about 0.4 * 9.81 * sin(30°) ≈ 2 N.
    assert np.linalg.norm(source.wrench[:3]) > 1.0


# ----- teach mode -----


def test_teach_mode_records_at_20_hz_and_refuses_commands(robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock) -> None:
    robot.start_teach()
    assert sdk.mode == 2 and robot.state is XArmState.TEACHING
    with pytest.raises(XArmError, match="only while streaming"):
        robot.send_action(ZERO_ACTION)

    original = sdk.get_joint_states

    def moving_hand(is_radian: bool | None = None, num: int = 3):  # type: ignore[no-untyped-def]
        sdk.hand_move([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])
        return original(is_radian=is_radian, num=num)

    sdk.get_joint_states = moving_hand  # type: ignore[method-assign]
    samples = robot.record_teach(1.0)
    assert len(samples) == 20
    np.testing.assert_allclose(np.diff([s.time_s for s in samples]), 0.05, atol=0.005)
    assert samples[-1].q_rad[0] - samples[0].q_rad[0] == pytest.approx(0.019)
    sdk.get_joint_states = original  # type: ignore[method-assign]

    robot.stop_teach()
    assert sdk.mode == 1 and robot.state is XArmState.STREAMING
    robot.get_observation()
    robot.send_action(ZERO_ACTION)
    # Streaming resumes where the technician left the arm, not where it was before.
    np.testing.assert_allclose(sdk.sent[-1][:N], samples[-1].q_rad, atol=1e-3)


def test_teach_needs_streaming_first(sdk: FakeXArmSdk, source: FakeWrenchSource, clock: FakeClock) -> None:
    robot = make(sdk, source, clock)
    with pytest.raises(RobotNotConnected):
        robot.start_teach()


# ----- error and warning codes -----


@pytest.mark.parametrize("code", sorted(CONTROLLER_ERRORS))
def test_every_controller_error_maps_to_its_state_and_blocks_commands(
    robot: XArmRobot, sdk: FakeXArmSdk, code: int
) -> None:
    expected = CONTROLLER_ERRORS[code].state
    sdk.raise_error(code)
    robot.get_observation()  # the report stream's error_code is polled every tick
    assert robot.state is expected and robot.fault is not None and robot.fault.code == code
    assert robot.state.is_fault
    with pytest.raises(XArmFaulted, match=f"code {code} "):
        robot.send_action(ZERO_ACTION)


def test_an_unlisted_error_code_is_a_controller_fault(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    sdk.raise_error(99)
    robot.get_observation()
    assert robot.state is XArmState.CONTROLLER_FAULT and "Unlisted" in robot.fault.title  # type: ignore[union-attr]


def test_an_error_seen_first_in_a_return_code_is_looked_up(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    robot.get_observation()
    sdk.raise_error(31)  # arrives between the observation and the command
    with pytest.raises(XArmFaulted, match="protective_stop: code 31"):
        robot.send_action(ZERO_ACTION)
    assert robot.state is XArmState.PROTECTIVE_STOP


@pytest.mark.parametrize("code", [*sorted(CONTROLLER_WARNINGS), 77])
def test_warnings_are_reported_without_stopping(robot: XArmRobot, sdk: FakeXArmSdk, code: int) -> None:
    sdk.raise_warning(code)
    robot.get_observation()
    assert robot.warning is not None and robot.warning.code == code
    assert robot.state is XArmState.STREAMING
    robot.send_action(ZERO_ACTION)


@pytest.mark.parametrize(
    ("call", "code", "error", "state"),
    [
        ("get_joint_states", -1, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("get_joint_states", 3, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("get_position", 4, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("get_position", 5, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("set_servo_angle_j", 6, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("set_servo_angle_j", 7, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("set_servo_angle_j", 8, XArmConnectionLost, XArmState.CONNECTION_LOST),
        ("set_servo_angle_j", -9, XArmFaulted, XArmState.EMERGENCY_STOP),
        ("set_servo_angle_j", -8, XArmCommandFailed, XArmState.STREAMING),
        ("set_servo_angle_j", -2, XArmCommandFailed, XArmState.STREAMING),
        ("set_servo_angle_j", 9, XArmCommandFailed, XArmState.STREAMING),
        ("set_servo_angle_j", 10, XArmCommandFailed, XArmState.STREAMING),
        ("set_servo_angle_j", 12, XArmCommandFailed, XArmState.STREAMING),
        ("set_servo_angle_j", -3, XArmCommandFailed, XArmState.STREAMING),
    ],
)
def test_api_return_codes_map_to_defined_states(
    robot: XArmRobot, sdk: FakeXArmSdk, call: str, code: int, error: type[Exception], state: XArmState
) -> None:
    sdk.fail_next(call, code)
    with pytest.raises(error, match=f"returned code {code} "):
        robot.get_observation()
        robot.send_action(ZERO_ACTION)
    assert robot.state is state


def test_warning_return_code_counts_as_done(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    sdk.raise_warning(11)
    sdk.fail_next("set_servo_angle_j", 2)
    robot.get_observation()
    robot.send_action(ZERO_ACTION)
    assert robot.state is XArmState.STREAMING and robot.warning is not None


# ----- recovery and disconnect -----


def test_a_person_resets_a_protective_stop(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    sdk.raise_error(31)
    robot.get_observation()
    with pytest.raises(XArmError, match="name of the person"):
        robot.reset_fault(by="")
    robot.reset_fault(by="tech. ana")
    assert robot.state is XArmState.STREAMING and robot.fault is None
    robot.get_observation()
    robot.send_action(ZERO_ACTION)


def test_reset_does_not_release_a_held_emergency_stop(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    sdk.raise_error(1, sticky=True)
    robot.get_observation()
    with pytest.raises(XArmFaulted, match="still present after reset by tech"):
        robot.reset_fault(by="tech")
    assert robot.state is XArmState.EMERGENCY_STOP


def test_connection_loss_mid_stream(robot: XArmRobot, sdk: FakeXArmSdk, source: FakeWrenchSource) -> None:
    robot.get_observation()
    robot.send_action(ZERO_ACTION)
    sdk.drop()
    with pytest.raises(XArmConnectionLost, match="connection closed"):
        robot.get_observation()
    assert robot.state is XArmState.CONNECTION_LOST
    with pytest.raises(XArmFaulted):
        robot.send_action(ZERO_ACTION)
    robot.disconnect()
    assert robot.state is XArmState.DISCONNECTED and source.stopped
    robot.disconnect()  # twice is fine
    with pytest.raises(RobotNotConnected):
        robot.get_observation()


def test_disconnect_stops_the_arm_then_releases_it(robot: XArmRobot, sdk: FakeXArmSdk) -> None:
    robot.disconnect()
    tail = sdk.calls[-2:]
    assert tail == ["set_state", "disconnect"] and sdk.state == 4 and not robot.is_connected


# ----- the arm's own F/T sensor as the wrench source -----


def test_the_wrench_period_is_the_sensors_not_the_servo_loops(robot: XArmRobot) -> None:
    """The safety layer counts a stale sensor in these periods: the FT300 streams at 100 Hz under a 200 Hz loop."""
    assert robot.control_period_s == pytest.approx(1.0 / robot.config.servo_rate_hz)
    assert robot.wrench_period_s == pytest.approx(0.008)  # the source's own
    assert XArmRobot(XArmConfig()).wrench_period_s == pytest.approx(0.010)  # the FT300's stream, before connecting
    assert XArmRobot(XArmConfig(wrench_source="xarm_ft")).wrench_period_s == pytest.approx(XARM_FT_PERIOD_S)


def test_xarm_ft_source_counts_only_new_samples(sdk: FakeXArmSdk, clock: FakeClock) -> None:
    sdk.connected = True
    src = XArmFtWrenchSource(sdk)  # type: ignore[arg-type]
    src.start()
    assert sdk.ft_enabled == 1
    sdk.ft_data = [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
    first = src.read()
    assert src.read().seq == first.seq  # same data: stale
    sdk.ft_data = [1.0, 2.0, 3.5, 0.1, 0.2, 0.3]
    assert src.read().seq == first.seq + 1
    sdk.fail_next("get_ft_sensor_data", 1)
    with pytest.raises(XArmCommandFailed, match="get_ft_sensor_data returned code 1"):
        src.read()


def test_xarm_ft_source_is_chosen_by_config(sdk: FakeXArmSdk, clock: FakeClock) -> None:
    robot = XArmRobot(
        XArmConfig(wrench_source="xarm_ft"), sdk=sdk, mount=ToolMount(mass_kg=0.0), clock=clock, sleep=clock.sleep
    )
    robot.connect()
    sdk.ft_data = [0.0, 0.0, -5.0, 0.0, 0.0, 0.0]
    assert robot.get_observation().pressing_force_n == pytest.approx(5.0)


def test_pose_to_matrix_is_a_rotation_in_xarm_rpy_order() -> None:
    T = pose_to_matrix([100.0, -50.0, 300.0, 0.3, -0.2, 1.1])
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(T[:3, 3], [0.1, -0.05, 0.3])

    def rot(axis: int, a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    np.testing.assert_allclose(R, rot(2, 1.1) @ rot(1, -0.2) @ rot(0, 0.3), atol=1e-12)


def test_a_late_tick_advances_the_target_by_the_time_that_passed(
    robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock
) -> None:
    """The box runs on its own clock: a target that advanced one nominal period after a tick that took two would
    move the arm at half the commanded speed (and the controller, seeing it slow, would wind the command up)."""
    dt = robot.control_period_s
    ddq = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in paced(clock, dt, 20):
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=ddq))
    v = robot.get_observation().dq_rad_s[0]  # the commanded velocity, 20 steps of 2 rad/s² · dt
    assert v == pytest.approx(20 * 2.0 * dt)
    before = sdk.sent[-1][0]
    assert robot._last_send_s is not None
    clock.t = robot._last_send_s + 2 * dt  # the next target comes one period late
    robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.zeros(N)))
    assert sdk.sent[-1][0] - before == pytest.approx(v * 2 * dt, rel=1e-6)
    before = sdk.sent[-1][0]
    clock.t = robot._last_send_s + 10 * dt  # a stall: the arm loses the time rather than jumping to catch up
    robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.zeros(N)))
    assert sdk.sent[-1][0] - before == pytest.approx(v * 3 * dt, rel=1e-6)
    assert robot.get_observation().dq_rad_s[0] == pytest.approx(v)  # the velocity is not scaled by the stall


def test_while_streaming_the_controller_gets_the_commanded_velocity_and_the_measured_one_is_kept(
    robot: XArmRobot, sdk: FakeXArmSdk, clock: FakeClock
) -> None:
    """The box's sampled velocity jumps between ~0 and a multiple of the commanded one between sparse targets;
    damping on it oscillated at half the tick rate through the double."""
    dt = robot.control_period_s
    for _ in paced(clock, dt, 10):
        robot.get_observation()
        robot.send_action(Action(tau_nm=np.zeros(N), ddq_rad_s2=np.full(N, 1.0)))
    sdk.dq = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # what the box sampled at that moment
    obs = robot.get_observation()
    np.testing.assert_allclose(obs.dq_rad_s, np.full(N, 10 * dt))
    np.testing.assert_allclose(robot.measured_dq_rad_s, sdk.dq[:N])
    robot.start_teach()  # no targets streamed: the measured velocity is the arm's
    np.testing.assert_allclose(robot.get_observation().dq_rad_s, sdk.dq[:N])
