"""``XArmRobot``: the ``Robot`` interface over the UFACTORY xArm 6 SDK, streaming joint targets in servo mode.

Lifecycle (see docs/xarm.md): ``connect`` enables the arm, sets its own protections (collision sensitivity,
probe-tip TCP, reduced mode with a TCP speed cap and a workspace box), reads them back and refuses to run if
they differ, starts the wrench source and enters servo mode. Each tick ``get_observation`` reads joints, tip
pose and wrench; ``send_action`` integrates the QP's joint accelerations into the next joint target. A
controller error moves the driver to a fault state (``codes.XArmState``) and every later command is refused
until a person calls ``reset_fault(by=...)``; nothing is cleared automatically.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from controller.errors import (
    FT300Error,
    RobotNotConnected,
    XArmCommandFailed,
    XArmConnectFailed,
    XArmConnectionLost,
    XArmError,
    XArmFaulted,
    XArmProtectionMismatch,
)
from controller.robots.base import Action, Observation, Robot
from controller.robots.config import XARM6_JOINT_LIMITS_RAD, XArmConfig
from controller.robots.ft300 import FT300Config, FT300Sensor
from controller.robots.xarm.codes import (
    API_HAS_ERROR,
    API_OK,
    CodeInfo,
    XArmState,
    api_code,
    controller_error,
    controller_warning,
)
from controller.robots.xarm.sdk import XArmSdk, load_sdk
from controller.robots.xarm.servo import ServoIntegrator
from controller.robots.xarm.streamer import ServoStreamer
from controller.robots.xarm.wrench_source import (
    XARM_FT_PERIOD_S,
    FT300WrenchSource,
    ToolMount,
    WrenchSource,
    XArmFtWrenchSource,
)
from controller.types import FloatArray

MODE_POSITION, MODE_SERVO, MODE_MANUAL = 0, 1, 2
STATE_READY, STATE_STOP = 0, 4


def pose_to_matrix(pose_mm_rad: list[float]) -> FloatArray:
    """xArm pose [x, y, z (mm), roll, pitch, yaw (rad)] -> (4, 4); R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, roll, pitch, yaw = (float(v) for v in pose_mm_rad[:6])
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = (x / 1000.0, y / 1000.0, z / 1000.0)
    return T


class XArmRobot(Robot):
    """The xArm 6 with an ultrasound probe; the wrench comes from a pluggable ``WrenchSource``."""

    def __init__(
        self,
        config: XArmConfig,
        *,
        sdk: XArmSdk | None = None,
        wrench_source: WrenchSource | None = None,
        mount: ToolMount | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.config = config
        self._sdk = sdk
        self._wrench_source = wrench_source
        self.mount = mount or ToolMount()
        self._clock, self._sleep = clock, sleep
        self._servo = ServoIntegrator(
            dt_s=1.0 / config.servo_rate_hz,
            dq_max_rad_s=config.max_joint_speed_rad_s,
            ddq_max_rad_s2=config.max_joint_acc_rad_s2,
            joint_limits_rad=XARM6_JOINT_LIMITS_RAD,
            max_tracking_error_rad=config.max_tracking_error_rad,
        )
        self._state = XArmState.DISCONNECTED
        self._fault: CodeInfo | None = None
        self._warning: CodeInfo | None = None
        self._q = np.zeros(self.dof)
        self._last_send_s: float | None = None
        self._dq_measured = np.zeros(self.dof)
        self._streamer: ServoStreamer | None = None
        self._R_world_sensor_at_zero = np.eye(3)
        self._R_world_probe = np.eye(3)

    # ----- status -----

    @property
    def state(self) -> XArmState:
        return self._state

    @property
    def fault(self) -> CodeInfo | None:
        """The controller error (or API failure) that put the driver in its fault state."""
        return self._fault

    @property
    def warning(self) -> CodeInfo | None:
        return self._warning

    @property
    def measured_dq_rad_s(self) -> FloatArray:
        """The joint velocities the controller last reported (``get_joint_states``), one feedback latency old."""
        return self._dq_measured.copy()

    @property
    def is_connected(self) -> bool:
        return self._state is not XArmState.DISCONNECTED

    @property
    def control_period_s(self) -> float:
        """The worker must tick at this period: each ``send_action`` advances the targets by one servo step."""
        return 1.0 / self.config.servo_rate_hz

    @property
    def wrench_period_s(self) -> float:
        if self._wrench_source is not None:
            return self._wrench_source.period_s
        if self.config.wrench_source == "xarm_ft":
            return XARM_FT_PERIOD_S
        return 1.0 / FT300Config().expected_rate_hz  # the FT300's stream: 100 Hz, under a 100–250 Hz servo loop

    # ----- lifecycle -----

    def connect(self) -> None:
        if self._state in (XArmState.STREAMING, XArmState.TEACHING):
            return
        if self._sdk is None:
            self._sdk = load_sdk(self.config.address)
        sdk = self._sdk
        if not sdk.connected:
            try:
                sdk.connect()
            except Exception as exc:  # the SDK raises a bare Exception on failure
                raise XArmConnectFailed(f"cannot reach the xArm controller at {self.config.address}: {exc}") from exc
            if not sdk.connected:
                raise XArmConnectFailed(f"the xArm SDK did not connect to {self.config.address}")
        self._state = XArmState.IDLE
        self._fault = None
        self._read_err_warn()
        if self._fault is not None:
            raise XArmFaulted(self._fault_message("at connect"))
        self._call(sdk.clean_warn(), "clean_warn")
        self._call(sdk.motion_enable(True), "motion_enable(True)")
        self._call(sdk.set_mode(MODE_POSITION), "set_mode(0)")
        self._call(sdk.set_state(STATE_READY), "set_state(0)")
        try:
            self._configure_protections(sdk)
            self._verify_protections(sdk)
        except XArmProtectionMismatch:
            self.disconnect()
            raise
        if self._wrench_source is None:
            self._wrench_source = self._default_wrench_source(sdk)
        try:
            self._wrench_source.start()
        except Exception:
            self.disconnect()
            raise
        self._enter_servo_mode()
        if self.config.zero_wrench_at_connect:
            self._zero_when_ready()

    def disconnect(self) -> None:
        if self._state is XArmState.DISCONNECTED or self._sdk is None:
            self._state = XArmState.DISCONNECTED
            return
        sdk = self._sdk
        self._stop_stream()
        try:
            if sdk.connected:
                sdk.set_state(STATE_STOP)  # stop executing servo targets before letting go
        finally:
            if self._wrench_source is not None:
                self._wrench_source.stop()
            sdk.disconnect()
            self._state = XArmState.DISCONNECTED

    # ----- per tick -----

    def get_observation(self) -> Observation:
        sdk = self._require_sdk()
        if not sdk.connected:
            self._lose_connection("the SDK reports the connection closed")
        code, states = sdk.get_joint_states(is_radian=True, num=2)
        self._call(code, "get_joint_states")
        q = np.asarray(states[0][: self.dof], dtype=float)
        self._dq_measured = np.asarray(states[1][: self.dof], dtype=float)
        # While streaming, the controller gets the velocity the arm is being driven at (the integrated target's),
        # not the box's sampled one: the box tracks each target within its own servo cycle, so between targets
        # the sampled velocity jumps between ~0 and a multiple of the commanded one (aliased at the tick rate), and
        # a controller damping on it oscillated at half the tick rate until the probe-speed stop (docs/xarm.md).
        # It is also the velocity the safety filter's q̇⁺ = q̇ + q̈ dt must start from to bound the next target.
        dq = self._servo.dq_target_rad_s if self._state is XArmState.STREAMING else self._dq_measured
        code, pose = sdk.get_position(is_radian=True)
        self._call(code, "get_position")
        T = pose_to_matrix(pose)
        self._q, self._R_world_probe = q, T[:3, :3]
        self._poll_err_warn(sdk)
        assert self._wrench_source is not None
        reading = self._wrench_source.read()
        wrench = self.mount.environment_wrench_world(reading.wrench_sensor, T[:3, :3], self._R_world_sensor_at_zero)
        return Observation(
            time_s=self._clock(),
            q_rad=q,
            dq_rad_s=dq,
            T_world_probe=T,
            wrench_world=wrench,
            wrench_seq=reading.seq,
        )

    def send_action(self, action: Action) -> Action:
        sdk = self._require_sdk()
        if self._state.is_fault:
            raise XArmFaulted(self._fault_message("command refused"))
        if self._state is not XArmState.STREAMING:
            raise XArmError(f"xArm is {self._state.value}; commands are accepted only while streaming (servo mode)")
        streamer = self._streamer
        if streamer is not None and streamer.failure is not None:
            code = streamer.failure
            self._stop_stream()
            self._call(code, "set_servo_angle_j (between ticks)")
        now = self._clock()
        elapsed = None if self._last_send_s is None else now - self._last_send_s
        step = self._servo.step(action.ddq_rad_s2, self._q, elapsed)
        self._last_send_s = now
        if streamer is not None:
            code = streamer.send(step.q_target_rad, step.dq_target_rad_s)
        else:
            code = sdk.set_servo_angle_j(step.q_target_rad.tolist(), is_radian=True)
        if code not in API_OK:
            self._stop_stream()
        self._call(code, "set_servo_angle_j")
        return Action(tau_nm=np.zeros(self.dof), ddq_rad_s2=step.ddq_applied_rad_s2)

    # ----- force sensor -----

    def zero_wrench(self) -> None:
        """Zero the F/T sensor here (probe in free air); gravity is then compensated from this pose."""
        assert self._wrench_source is not None
        self._wrench_source.zero()
        self._R_world_sensor_at_zero = self._R_world_probe @ self.mount.R_probe_sensor

    def _zero_when_ready(self) -> None:
        """Zero the F/T sensor at the connect pose (the arm parked, the probe in free air) as soon as it has the
        samples zeroing needs; a sensor that cannot be zeroed in ``zero_timeout_s`` fails the connect."""
        deadline = self._clock() + self.config.zero_timeout_s
        while True:
            self.get_observation()  # reads the wrench source, and the pose the bias belongs to
            try:
                self.zero_wrench()
                return
            except (FT300Error, XArmCommandFailed) as exc:
                if self._clock() >= deadline:
                    self.disconnect()
                    raise XArmError(
                        f"the F/T sensor could not be zeroed at connect within {self.config.zero_timeout_s} s: {exc}"
                    ) from exc
            self._sleep(0.02)

    # ----- teach mode -----

    def start_teach(self) -> None:
        """Manual mode (2): the arm follows the technician's hands; ``send_action`` is refused meanwhile."""
        sdk = self._require_sdk()
        if self._state is not XArmState.STREAMING:
            raise XArmError(f"teach mode starts from streaming; the xArm is {self._state.value}")
        self._stop_stream()
        self._call(sdk.set_mode(MODE_MANUAL), "set_mode(2)")
        self._call(sdk.set_state(STATE_READY), "set_state(0)")
        self._sleep(self.config.mode_settle_s)
        self._state = XArmState.TEACHING

    def record_teach(self, duration_s: float) -> list[Observation]:
        """Sample a kinesthetic demonstration at ``teach_rate_hz`` for ``duration_s``."""
        if self._state is not XArmState.TEACHING:
            raise XArmError(f"record_teach needs teach mode; the xArm is {self._state.value}")
        period = 1.0 / self.config.teach_rate_hz
        samples: list[Observation] = []
        start = self._clock()
        n = round(duration_s * self.config.teach_rate_hz)
        for k in range(n):
            wait = start + k * period - self._clock()
            if wait > 0:
                self._sleep(wait)
            samples.append(self.get_observation())
            if self._state is not XArmState.TEACHING:
                break
        return samples

    def stop_teach(self) -> None:
        """Back to servo mode, holding where the technician left the arm."""
        if self._state is not XArmState.TEACHING:
            raise XArmError(f"stop_teach needs teach mode; the xArm is {self._state.value}")
        self._enter_servo_mode()

    # ----- recovery -----

    def reset_fault(self, by: str) -> None:
        """A person clears the arm's error and re-enables it; the driver never does this by itself."""
        if not isinstance(by, str) or not by.strip():
            raise XArmError(f"reset_fault needs the name of the person resetting, got by={by!r}")
        sdk = self._require_sdk()
        if not sdk.connected:
            raise XArmConnectionLost("the xArm is not connected; reconnect (disconnect, then connect) instead")
        self._call(sdk.clean_error(), "clean_error")
        self._call(sdk.clean_warn(), "clean_warn")
        self._fault, self._warning = None, None
        self._state = XArmState.IDLE
        self._read_err_warn()
        if self._fault is not None:
            raise XArmFaulted(self._fault_message(f"still present after reset by {by.strip()}"))
        self._call(sdk.motion_enable(True), "motion_enable(True)")
        self._enter_servo_mode()

    # ----- internals -----

    def _require_sdk(self) -> XArmSdk:
        if self._sdk is None or self._state is XArmState.DISCONNECTED:
            raise RobotNotConnected("XArmRobot needs connect() first")
        return self._sdk

    def _default_wrench_source(self, sdk: XArmSdk) -> WrenchSource:
        if self.config.wrench_source == "xarm_ft":
            return XArmFtWrenchSource(sdk)
        return FT300WrenchSource(FT300Sensor(FT300Config(port=self.config.ft300_port)))

    def _configure_protections(self, sdk: XArmSdk) -> None:
        c = self.config
        self._call(sdk.set_collision_sensitivity(c.collision_sensitivity), "set_collision_sensitivity")
        self._call(sdk.set_tcp_offset(list(c.tcp_offset_mm_rad), is_radian=True), "set_tcp_offset")
        self._call(sdk.set_reduced_max_tcp_speed(c.reduced_max_tcp_speed_mm_s), "set_reduced_max_tcp_speed")
        self._call(sdk.set_reduced_tcp_boundary(list(c.reduced_tcp_boundary_mm)), "set_reduced_tcp_boundary")
        # The reduced-mode limits take effect when reduced mode is (re)enabled, so it goes last.
        self._call(sdk.set_reduced_mode(True), "set_reduced_mode(True)")

    def _protection_mismatches(self, sdk: XArmSdk) -> list[str]:
        c = self.config
        wrong = []
        if sdk.collision_sensitivity != c.collision_sensitivity:
            wrong.append(f"collision_sensitivity set {c.collision_sensitivity}, reads {sdk.collision_sensitivity}")
        if not sdk.is_reduced_mode:
            wrong.append("reduced mode set on, reads off")
        if abs(float(sdk.reduced_max_tcp_speed) - c.reduced_max_tcp_speed_mm_s) > 0.5:
            wrong.append(
                f"reduced_max_tcp_speed set {c.reduced_max_tcp_speed_mm_s} mm/s, reads {sdk.reduced_max_tcp_speed}"
            )
        boundary = [round(float(b)) for b in sdk.reduced_tcp_boundary]
        if boundary != list(c.reduced_tcp_boundary_mm):
            wrong.append(f"reduced_tcp_boundary set {list(c.reduced_tcp_boundary_mm)} mm, reads {boundary}")
        return wrong

    def _verify_protections(self, sdk: XArmSdk) -> None:
        """Poll the SDK's properties (fed by its report stream) until they show what was set, or give up."""
        deadline = self._clock() + self.config.readback_timeout_s
        while True:
            wrong = self._protection_mismatches(sdk)
            if not wrong:
                return
            if self._clock() >= deadline:
                raise XArmProtectionMismatch(
                    "the xArm's own protections did not read back as set within "
                    f"{self.config.readback_timeout_s} s, so the driver refuses to run: " + "; ".join(wrong)
                )
            self._sleep(0.02)

    def _enter_servo_mode(self) -> None:
        sdk = self._require_sdk()
        self._call(sdk.set_mode(MODE_SERVO), "set_mode(1)")
        self._call(sdk.set_state(STATE_READY), "set_state(0)")
        self._sleep(self.config.mode_settle_s)
        code, angles = sdk.get_servo_angle(is_radian=True)
        self._call(code, "get_servo_angle")
        self._q = np.asarray(angles[: self.dof], dtype=float)
        self._servo.reset(self._q)
        self._last_send_s = None  # the first target after (re)entering servo mode: one period
        self._stop_stream()
        if self.config.stream_rate_hz:
            # The stream carries a target on for at most the integrator's longest step, then holds.
            self._streamer = ServoStreamer(sdk, self.config.stream_rate_hz, self._servo.max_step_s)
            self._streamer.start()
        self._state = XArmState.STREAMING

    def _call(self, code: int, call: str) -> None:
        """Map an SDK return code to the driver's state; raise unless the call was carried out."""
        if code in API_OK:
            if code == 2:
                self._read_err_warn()
            return
        info = api_code(code)
        if code == API_HAS_ERROR or code in (-2, 9):
            self._read_err_warn()
            if self._fault is not None:
                raise XArmFaulted(self._fault_message(f"{call} returned code {code} ({info.title})"))
        if info.state is XArmState.CONNECTION_LOST:
            self._lose_connection(f"{call} returned code {code} ({info.title})")
        if info.state is not None:
            self._set_fault(info)
            raise XArmFaulted(self._fault_message(f"{call} returned code {code} ({info.title})"))
        raise XArmCommandFailed(f"xArm {call} returned code {code} ({info.title}); expected 0")

    def _read_err_warn(self) -> None:
        assert self._sdk is not None
        code, (err, warn) = self._sdk.get_err_warn_code()
        if code not in API_OK:
            info = api_code(code)
            if info.state is XArmState.CONNECTION_LOST:
                self._lose_connection(f"get_err_warn_code returned code {code} ({info.title})")
            raise XArmCommandFailed(f"xArm get_err_warn_code returned code {code} ({info.title}); expected 0")
        self._apply_err_warn(int(err), int(warn))

    def _poll_err_warn(self, sdk: XArmSdk) -> None:
        # The properties come from the report stream: no round trip, so they are read every tick.
        self._apply_err_warn(int(sdk.error_code), int(sdk.warn_code))

    def _apply_err_warn(self, err: int, warn: int) -> None:
        self._warning = controller_warning(warn) if warn else None
        if err:
            self._set_fault(controller_error(err))

    def _stop_stream(self) -> None:
        streamer, self._streamer = self._streamer, None
        if streamer is not None:
            streamer.stop()

    def _set_fault(self, info: CodeInfo) -> None:
        if self._streamer is not None:
            self._streamer.hold()  # nothing more is sent until a person resets the fault
        if self._state.is_fault:
            return  # the first fault is the one a person must see
        self._fault = info
        self._state = info.state if info.state is not None else XArmState.CONTROLLER_FAULT

    def _lose_connection(self, why: str) -> None:
        if self._streamer is not None:
            self._streamer.hold()
        self._fault = CodeInfo(-1, why, XArmState.CONNECTION_LOST)
        self._state = XArmState.CONNECTION_LOST
        raise XArmConnectionLost(f"lost the xArm at {self.config.address}: {why}")

    def _fault_message(self, context: str) -> str:
        f = self._fault
        what = f"{self._state.value}: code {f.code} ({f.title})" if f is not None else self._state.value
        return f"xArm {what}; {context}. A person must clear it and call reset_fault(by=...)"
