"""``ControllerBox``: what the xArm 6 controller box does with the SDK's calls, over the PyBullet arm (``SimRobot``).

The box runs its own servo cycle (``servo_cycle_hz``, 250 Hz as the real box): at each cycle it latches the newest
``set_servo_angle_j`` target and samples the joints; between cycles the physics (``physics_dt_s``) tracks the
target interpolated across the cycle with a stiff computed-torque joint controller (the real box's position
loop; the arm is position-controlled, never torque-commanded from outside). Joint states are answered from the
feedback samples ``feedback_latency_s`` old, so they lag the commands as the real ones do.

Calls return the SDK's codes (``controller.robots.xarm.codes``) for what the SDK gets from the real controller:
9 a move while not enabled / not in servo mode / not ready, −8 a joint target out of the xArm 6's range,
1 a move while an error is pending, 12 a parameter the controller refuses. Errors the box raises by itself:
23 the measured joints beyond their range, 24 a servo target that asks for more than the joint speed limit,
35 the TCP outside the reduced-mode boundary. An error stops the arm (state 4, holding where it is) until
``clean_error`` (which an e-stop still pressed survives), ``motion_enable`` and ``set_state(0)``.

Every PyBullet call happens on the physics thread (``step``); the calls read what it cached, under one lock.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from controller.robots.base import Action
from controller.robots.config import XARM6_JOINT_LIMITS_RAD
from controller.robots.sim import SimRobot
from controller.robots.xarm.robot import pose_to_matrix
from controller.robots.xarm.wrench_source import GRAVITY_WORLD_M_S2, ToolMount
from controller.types import FloatArray

MODE_POSITION, MODE_SERVO, MODE_MANUAL = 0, 1, 2
STATE_MOVING, STATE_SLEEPING, STATE_PAUSED, STATE_STOPPED = 1, 2, 3, 4
OK, HAS_ERROR, HAS_WARN, NOT_READY, PARAMETER_ERROR, OUT_OF_RANGE = 0, 1, 2, 9, 12, -8
ERROR_ESTOP_BUTTON, ERROR_JOINT_LIMIT, ERROR_SPEED, ERROR_COLLISION, ERROR_BOUNDARY = 1, 23, 24, 31, 35
N_REPORTED = 7  # the SDK's joint lists have 7 entries; an xArm 6 pads the seventh with 0


@dataclass(frozen=True)
class BoxConfig:
    physics_dt_s: float = 0.002  # the PyBullet step; two per servo cycle
    servo_cycle_hz: float = 250.0  # the box's own servo cycle (servo_j targets latched, joints sampled)
    feedback_latency_s: float = 0.004  # joint states answered are this old (one servo cycle)
    position_bandwidth_hz: float = 20.0  # the joint position loop (critically damped)
    max_joint_speed_rad_s: float = math.pi  # xArm 6: 180 °/s per joint
    joint_limits_rad: tuple[tuple[float, float], ...] = XARM6_JOINT_LIMITS_RAD
    # The FT300's own imperfections: a constant offset (what zeroing removes) and white noise, sensor axes.
    ft_offset_sensor: tuple[float, float, float, float, float, float] = (1.2, -0.8, 2.5, 0.02, -0.01, 0.005)
    ft_noise_force_n: float = 0.05
    ft_noise_torque_nm: float = 0.002
    seed: int = 0

    def __post_init__(self) -> None:
        from controller.errors import ConfigError

        if not 0 < self.physics_dt_s <= 0.005:
            raise ConfigError(f"double.physics_dt_s={self.physics_dt_s}; allowed (0, 0.005] s")
        if not 100.0 <= self.servo_cycle_hz <= 1000.0:
            raise ConfigError(f"double.servo_cycle_hz={self.servo_cycle_hz}; allowed 100–1000 Hz")
        if self.servo_cycle_hz * self.physics_dt_s > 1.0 + 1e-9:
            raise ConfigError(
                f"double.physics_dt_s={self.physics_dt_s} s is longer than a servo cycle (1/{self.servo_cycle_hz} s)"
            )
        if not 0 <= self.feedback_latency_s <= 0.1:
            raise ConfigError(f"double.feedback_latency_s={self.feedback_latency_s}; allowed 0–0.1 s")


@dataclass
class _Protections:
    collision_sensitivity: int = 0
    reduced_mode: bool = False
    reduced_max_tcp_speed_mm_s: float = 250.0
    reduced_tcp_boundary_mm: list[int] = field(default_factory=lambda: [9999, -9999, 9999, -9999, 9999, -9999])
    tcp_offset_mm_rad: list[float] = field(default_factory=lambda: [0.0] * 6)


@dataclass(frozen=True)
class _Feedback:
    time_s: float
    q_rad: FloatArray
    dq_rad_s: FloatArray
    tau_nm: FloatArray


def tool_mount_of(robot: SimRobot) -> ToolMount:
    """The FT300 as it really sits in the simulated arm: its frame is the probe link's, the tip below it."""
    inertial = robot.probe_inertial
    return ToolMount(
        R_probe_sensor=np.eye(3),
        p_probe_sensor_m=-np.asarray(inertial.tip_in_probe_m, dtype=float),
        mass_kg=float(inertial.mass_kg),
        com_sensor_m=np.asarray(inertial.com_in_probe_m, dtype=float),
    )


def matrix_to_xarm_pose(T: FloatArray) -> list[float]:
    """(4, 4) -> xArm pose [x, y, z (mm), roll, pitch, yaw (rad)], R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = T[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
        yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    else:  # gimbal lock: put it all in yaw
        roll, yaw = 0.0, math.atan2(-float(R[0, 1]), float(R[1, 1]))
    p = T[:3, 3] * 1000.0
    return [float(p[0]), float(p[1]), float(p[2]), roll, pitch, yaw]


class ControllerBox:
    """The xArm controller's state machine and servo loop; one per double, shared by its client connections."""

    def __init__(self, robot: SimRobot, config: BoxConfig | None = None) -> None:
        self.config = config or BoxConfig()
        self.robot = robot
        self._lock = threading.Lock()
        self._rng = np.random.default_rng(self.config.seed)
        self.mode, self.state = MODE_POSITION, STATE_STOPPED
        self._pending_mode = MODE_POSITION
        self.enabled = False
        self.error_code, self.warn_code = 0, 0
        self._estop_pressed = False
        self.protections = _Protections()
        self.time_s = 0.0
        self.steps = 0
        self._push_world_n = np.zeros(3)
        self._ft_zero_sensor = np.zeros(6)
        self._ft_enabled = 0
        self._ft_offset = np.asarray(self.config.ft_offset_sensor, dtype=float)
        self._ft_noise = np.array([self.config.ft_noise_force_n] * 3 + [self.config.ft_noise_torque_nm] * 3)
        self._cycle_steps = max(1, round(1.0 / (self.config.servo_cycle_hz * self.config.physics_dt_s)))
        self._feedback: deque[_Feedback] = deque(maxlen=64)
        self._target_time_s = -math.inf
        self._started = False

    # ----- lifecycle (physics thread) -----

    def start(self) -> None:
        """Connect the world and sample it once; call on the physics thread before ``step``."""
        self.robot.connect()
        c = self.robot.client_id
        self._flange_link = self.robot.arm_joints[-1]  # link6: the xArm's flange, where its TCP offset starts
        self.mount = tool_mount_of(self.robot)
        obs = self._obs = self.robot.get_observation()
        self._q_hold = obs.q_rad.copy()
        self._target_prev = self._q_hold.copy()
        self._target_next = self._q_hold.copy()
        self._target_latest = self._q_hold.copy()
        self._wrench_sensor = self._sensor_wrench(obs.wrench_world, obs.T_world_probe)
        self._T_world_flange = self._flange_pose(c)
        self._T_world_tip, self._contact_n = obs.T_world_probe, 0.0
        omega = 2 * math.pi * self.config.position_bandwidth_hz
        self._kp, self._kd = omega**2, 2 * omega
        self._sample(obs.q_rad, obs.dq_rad_s, np.zeros(6))
        self._started = True

    # ----- the servo cycle and the physics (physics thread) -----

    def step(self) -> None:
        """One physics step: the joint position loop towards the interpolated target, then PyBullet's step."""
        robot, c = self.robot, self.robot.client_id
        obs = self._obs  # the state after the last step: nothing else moves the world between steps
        q, dq = obs.q_rad, obs.dq_rad_s
        with self._lock:
            phase = self.steps % self._cycle_steps
            if phase == 0:
                self._latch_target(q)
            s = (phase + 1) / self._cycle_steps
            q_ref = self._target_prev + s * (self._target_next - self._target_prev)
            dq_ref = (self._target_next - self._target_prev) * self.config.servo_cycle_hz
            free = self.mode == MODE_MANUAL and self.state in (STATE_MOVING, STATE_SLEEPING) and not self.error_code
            push = self._push_world_n.copy()
        # Manual mode: gravity compensated and lightly damped (the technician moves the arm); else the position loop.
        ddq = -2.0 * dq if free else self._kp * (q_ref - q) + self._kd * (dq_ref - dq)
        tau = np.asarray(
            pb.calculateInverseDynamics(robot.robot_id, q.tolist(), dq.tolist(), ddq.tolist(), physicsClientId=c)
        )
        if np.any(push):
            pb.applyExternalForce(
                robot.robot_id, robot.probe_link, push.tolist(), obs.T_world_probe[:3, 3].tolist(), pb.WORLD_FRAME,
                physicsClientId=c,
            )  # fmt: skip
        applied = robot.send_action(Action(tau_nm=tau, ddq_rad_s2=ddq))
        after = self._obs = robot.get_observation()
        T_flange = self._flange_pose(c)
        wrench_sensor = self._sensor_wrench(after.wrench_world, after.T_world_probe)
        contact_n = sum(reading.normal_force_n for reading in robot.soft_readings.values())
        with self._lock:
            self._T_world_tip, self._contact_n = after.T_world_probe, float(contact_n)
            self.steps += 1
            self.time_s += self.config.physics_dt_s
            self._T_world_flange = T_flange
            self._wrench_sensor = wrench_sensor
            if self.steps % self._cycle_steps == 0:
                self._sample(after.q_rad, after.dq_rad_s, applied.tau_nm)
                self._check_limits(after.q_rad, T_flange)

    def _latch_target(self, q_measured: FloatArray) -> None:
        """Start of a servo cycle: the newest target becomes the segment's end (the arm holds when not moving)."""
        moving = self.mode == MODE_SERVO and self.state == STATE_MOVING and self.enabled and not self.error_code
        if not moving:
            if self.mode != MODE_MANUAL:
                self._target_latest = self._target_next.copy()  # hold the last target
            else:
                self._target_latest = q_measured.copy()  # after manual mode: hold where the hand left it
        self._target_prev = self._target_next
        self._target_next = self._target_latest.copy()

    def _sample(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> None:
        self._feedback.append(_Feedback(self.time_s, q.copy(), dq.copy(), np.asarray(tau, dtype=float).copy()))

    def _check_limits(self, q: FloatArray, T_flange: FloatArray) -> None:
        limits = self.config.joint_limits_rad
        if any(not lo <= qi <= hi for qi, (lo, hi) in zip(q, limits, strict=True)):
            self._raise(ERROR_JOINT_LIMIT)
        if self.protections.reduced_mode:
            x, y, z = (self._tcp_pose_locked(T_flange)[:3, 3] * 1000.0).tolist()
            b = self.protections.reduced_tcp_boundary_mm
            if not (b[1] <= x <= b[0] and b[3] <= y <= b[2] and b[5] <= z <= b[4]):
                self._raise(ERROR_BOUNDARY)

    def _flange_pose(self, c: int) -> FloatArray:
        link = pb.getLinkState(self.robot.robot_id, self._flange_link, computeForwardKinematics=True, physicsClientId=c)
        T = np.eye(4)
        T[:3, :3] = np.asarray(pb.getMatrixFromQuaternion(link[5])).reshape(3, 3)
        T[:3, 3] = link[4]
        return T

    def _sensor_wrench(self, wrench_world: FloatArray, T_world_probe: FloatArray) -> FloatArray:
        """What the FT300 reads, before its noise: the contact in its axes, plus the probe's weight and its offset."""
        m = self.mount
        R_wp = T_world_probe[:3, :3]
        f_probe = R_wp.T @ wrench_world[:3]
        tau_tip_probe = R_wp.T @ wrench_world[3:]
        p = m.p_probe_sensor_m
        p_cross_f = np.array(
            [
                p[1] * f_probe[2] - p[2] * f_probe[1],
                p[2] * f_probe[0] - p[0] * f_probe[2],
                p[0] * f_probe[1] - p[1] * f_probe[0],
            ]
        )  # np.cross costs ~30 µs a call: a third of the step
        R_world_sensor = R_wp @ m.R_probe_sensor
        g_sensor = R_world_sensor.T @ (m.mass_kg * GRAVITY_WORLD_M_S2)
        c = m.com_sensor_m
        g_moment = np.array(
            [
                c[1] * g_sensor[2] - c[2] * g_sensor[1],
                c[2] * g_sensor[0] - c[0] * g_sensor[2],
                c[0] * g_sensor[1] - c[1] * g_sensor[0],
            ]
        )
        raw = np.empty(6)
        raw[:3] = m.R_probe_sensor.T @ f_probe + g_sensor
        raw[3:] = m.R_probe_sensor.T @ (tau_tip_probe - p_cross_f) + g_moment
        return raw + self._ft_offset

    def _raise(self, code: int) -> None:
        if not self.error_code:
            self.error_code = code
        self.state = STATE_STOPPED
        self._target_latest = self._target_next.copy()

    def _tcp_pose_locked(self, T_flange: FloatArray) -> FloatArray:
        return T_flange @ pose_to_matrix(self.protections.tcp_offset_mm_rad)

    # ----- what the network threads read -----

    def report(self) -> dict[str, object]:
        """The report stream's content (the SDK's properties)."""
        with self._lock:
            p = self.protections
            return {
                "mode": self.mode,
                "state": self.state,
                "error_code": self.error_code,
                "warn_code": self.warn_code,
                "collision_sensitivity": p.collision_sensitivity,
                "is_reduced_mode": p.reduced_mode,
                "reduced_max_tcp_speed": p.reduced_max_tcp_speed_mm_s,
                "reduced_tcp_boundary": list(p.reduced_tcp_boundary_mm),
            }

    def ft300_wrench_sensor(self) -> FloatArray:
        """One FT300 sample: the present reading with the sensor's white noise."""
        with self._lock:
            reading = np.asarray(self._wrench_sensor).copy()
            noise = self._rng.normal(0.0, 1.0, 6) * self._ft_noise
        return reading + noise

    def status(self) -> dict[str, object]:
        """The world's truth, for tests, the simulated scanner and the operator of the double: time, steps, the TCP
        as the box computes it, the probe tip and the skin's push on it as the physics has them."""
        with self._lock:
            return {
                "time_s": self.time_s,
                "steps": self.steps,
                "tcp_pose": matrix_to_xarm_pose(self._tcp_pose_locked(self._T_world_flange)),
                "wrench_sensor": np.asarray(self._wrench_sensor).tolist(),
                "T_world_tip": np.asarray(self._T_world_tip).tolist(),
                "contact_force_n": self._contact_n,
                "estop_pressed": self._estop_pressed,
            }

    # ----- the SDK's calls (network threads) -----

    def _ret(self) -> int:
        return HAS_ERROR if self.error_code else HAS_WARN if self.warn_code else OK

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        with self._lock:
            self.enabled = bool(enable)
            return OK  # the SDK rewrites 1/2 to 0 for state calls

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        with self._lock:
            if mode not in (MODE_POSITION, MODE_SERVO, MODE_MANUAL):
                return PARAMETER_ERROR
            self._pending_mode = int(mode)  # takes effect at the next set_state(0), as on the real box
            return OK

    def set_state(self, state: int = 0) -> int:
        with self._lock:
            if state not in (0, STATE_PAUSED, STATE_STOPPED):
                return PARAMETER_ERROR
            if self.error_code:
                return OK  # nothing moves while an error is pending; the SDK answers 0 for state calls
            if state == 0:
                self.mode = self._pending_mode
                self.state = STATE_MOVING if self.enabled else STATE_STOPPED
                if self.mode == MODE_SERVO:
                    self._target_latest = self._target_next.copy()
            else:
                self.state = int(state)
            return OK

    def get_err_warn_code(self, show: bool = False, lang: str = "en") -> list[object]:
        with self._lock:
            return [OK, [self.error_code, self.warn_code]]

    def clean_error(self) -> int:
        with self._lock:
            if not self._estop_pressed:
                self.error_code = 0
            return OK

    def clean_warn(self) -> int:
        with self._lock:
            self.warn_code = 0
            return OK

    def set_servo_angle_j(self, angles: list[float], *args: object, **kwargs: object) -> int:
        try:
            target = np.asarray([float(a) for a in angles[:6]])
        except (TypeError, ValueError):
            return PARAMETER_ERROR
        if target.shape != (6,) or not np.all(np.isfinite(target)):
            return PARAMETER_ERROR
        with self._lock:
            limits = self.config.joint_limits_rad
            if any(not lo <= t <= hi for t, (lo, hi) in zip(target, limits, strict=True)):
                return OUT_OF_RANGE
            if self.error_code:
                return HAS_ERROR
            if not (self.enabled and self.mode == MODE_SERVO and self.state == STATE_MOVING):
                return NOT_READY
            # A target further than the joint speed limit allows since the last one (at least one servo cycle):
            # the controller stops with its speed error, as the real one does on a jump.
            elapsed = max(self.time_s - self._target_time_s, 1.0 / self.config.servo_cycle_hz)
            if np.max(np.abs(target - self._target_latest)) > self.config.max_joint_speed_rad_s * elapsed:
                self._raise(ERROR_SPEED)
                return HAS_ERROR
            self._target_latest = target
            self._target_time_s = self.time_s
            return self._ret()

    def get_servo_angle(
        self, servo_id: int | None = None, is_radian: bool | None = None, is_real: bool = False
    ) -> list[object]:
        with self._lock:
            return [OK, _pad(self._feedback_at_latency().q_rad)]

    def get_joint_states(self, is_radian: bool | None = None, num: int = 3) -> list[object]:
        with self._lock:
            f = self._feedback_at_latency()
            return [OK, [_pad(f.q_rad), _pad(f.dq_rad_s), _pad(f.tau_nm)][: max(1, min(3, int(num)))]]

    def get_position(self, is_radian: bool | None = None) -> list[object]:
        with self._lock:
            return [OK, matrix_to_xarm_pose(self._tcp_pose_locked(self._T_world_flange))]

    def _feedback_at_latency(self) -> _Feedback:
        newest = self._feedback[-1]
        cutoff = newest.time_s - self.config.feedback_latency_s + 1e-9
        for sample in reversed(self._feedback):
            if sample.time_s <= cutoff:
                return sample
        return self._feedback[0]

    def set_collision_sensitivity(self, value: int, wait: bool = True) -> int:
        with self._lock:
            if not isinstance(value, int) or not 0 <= value <= 5:
                return PARAMETER_ERROR
            self.protections.collision_sensitivity = value
            return self._ret()

    def set_tcp_offset(self, offset: list[float], *args: object, **kwargs: object) -> int:
        with self._lock:
            if len(offset) != 6 or not all(math.isfinite(float(v)) for v in offset):
                return PARAMETER_ERROR
            self.protections.tcp_offset_mm_rad = [float(v) for v in offset]
            return OK

    def set_reduced_mode(self, on: bool) -> int:
        with self._lock:
            self.protections.reduced_mode = bool(on)
            return self._ret()

    def set_reduced_max_tcp_speed(self, speed: float) -> int:
        with self._lock:
            if not 0 < float(speed) <= 1000.0:
                return PARAMETER_ERROR
            self.protections.reduced_max_tcp_speed_mm_s = float(speed)
            return self._ret()

    def set_reduced_tcp_boundary(self, boundary: list[int]) -> int:
        with self._lock:
            if len(boundary) != 6:
                return PARAMETER_ERROR
            self.protections.reduced_tcp_boundary_mm = [int(b) for b in boundary]
            return self._ret()

    # The arm's own F/T sensor port: the double reports the same physics as the FT300 does.
    def set_ft_sensor_enable(self, on_off: int) -> int:
        with self._lock:
            self._ft_enabled = int(on_off)
            return OK

    def set_ft_sensor_zero(self) -> int:
        with self._lock:
            self._ft_zero_sensor = np.asarray(self._wrench_sensor).copy()
            return OK

    def get_ft_sensor_data(self, is_raw: bool = False) -> list[object]:
        with self._lock:
            if not self._ft_enabled:
                return [NOT_READY, [0.0] * 6]
            w = np.asarray(self._wrench_sensor) - (0.0 if is_raw else self._ft_zero_sensor)
            return [OK, w.tolist()]

    # ----- the world's hand (tests and fault drills; not part of the SDK) -----

    def double_push(self, force_world_n: list[float]) -> int:
        """A steady external force on the probe [N, world axes], as a hand or a body pushing on it."""
        with self._lock:
            self._push_world_n = np.asarray([float(v) for v in force_world_n[:3]])
            return OK

    def double_press_estop(self) -> int:
        with self._lock:
            self._estop_pressed = True
            self._raise(ERROR_ESTOP_BUTTON)
            return OK

    def double_release_estop(self) -> int:
        with self._lock:
            self._estop_pressed = False
            return OK

    def double_raise_error(self, code: int) -> int:
        """The controller detects an error of its own (e.g. 31 collision, 23 joint limit)."""
        with self._lock:
            self._raise(int(code))
            return OK

    def double_raise_warning(self, code: int) -> int:
        with self._lock:
            self.warn_code = int(code)
            return OK


def _pad(values: FloatArray) -> list[float]:
    out = [float(v) for v in values]
    return out + [0.0] * (N_REPORTED - len(out))
