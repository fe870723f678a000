"""The calibration wiggle: the probe pressed on the back over the spine, slid sinusoidally along its lateral axis
(±5 mm at 0.5 Hz for 10 s by default) while the images and every tick's pose are recorded.

The wiggle runs on any ``Robot`` through the same force/motion controller as a scan (``ForceMotionController``
with a normal contact): the position follows the sine along the probe's x axis, the orientation holds, the
pressing force is ramped to ``force_n`` first. It starts with the probe already resting on the skin (placed by the
technician in teach mode, or by the simulated world). The images are kept as the source delivered them: the probe
calibration detects the target in them afterwards, as often as it needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controller.control import ControllerConfig, ForceMotionController
from controller.dynamics import ArmModel
from controller.errors import CalibrationError, QpError
from controller.qp import ContactModel
from controller.robots.base import Robot
from controller.sensing.poses import PoseHistory
from controller.sensing.ultrasound import UltrasoundImage, UltrasoundSource
from controller.tasks import References
from controller.types import FloatArray

MIN_AMPLITUDE_MM = 2.0  # less and the image's motion is lost in the detector's noise


@dataclass(frozen=True)
class WiggleConfig:
    amplitude_mm: float = 5.0
    frequency_hz: float = 0.5
    duration_s: float = 10.0
    force_n: float = 5.0
    force_ramp_s: float = 1.0
    settle_s: float = 0.5  # after the ramp, before the motion
    friction_mu: float = 0.05

    def __post_init__(self) -> None:
        if not (math.isfinite(self.amplitude_mm) and MIN_AMPLITUDE_MM <= self.amplitude_mm <= 10.0):
            raise CalibrationError(
                f"wiggle amplitude_mm={self.amplitude_mm} is outside {MIN_AMPLITUDE_MM}–10 mm: too little motion "
                "gives no usable signal, more leaves the spinous process's neighbourhood; use ±5 mm"
            )
        if not 0.1 <= self.frequency_hz <= 2.0:
            raise CalibrationError(f"wiggle frequency_hz={self.frequency_hz} is outside 0.1–2 Hz; use 0.5 Hz")
        if not 4.0 <= self.duration_s <= 60.0:
            raise CalibrationError(f"wiggle duration_s={self.duration_s} is outside 4–60 s; use 10 s")
        if self.duration_s * self.frequency_hz < 2.0:
            raise CalibrationError(
                f"a wiggle of {self.duration_s} s at {self.frequency_hz} Hz has fewer than 2 periods; make it longer"
            )
        if not 1.0 <= self.force_n <= 15.0:
            raise CalibrationError(f"wiggle force_n={self.force_n} is outside 1–15 N; use 5 N")

    @property
    def peak_speed_m_s(self) -> float:
        return 2 * math.pi * self.frequency_hz * self.amplitude_mm * 1e-3


@dataclass(frozen=True)
class WiggleRecording:
    """Everything the probe calibration needs from one wiggle (robot clock throughout)."""

    poses: PoseHistory  # every tick of the wiggle
    pose_time_s: FloatArray  # (n,) tick times
    T_world_probe: FloatArray  # (n, 4, 4) [m] the tip's pose at each tick (forward kinematics)
    probe_lateral_mm: FloatArray  # (n,) the tip's position along its starting x axis (the probe's motion signal)
    force_n: FloatArray  # (n,) the pressing force along the wiggle
    images: tuple[UltrasoundImage, ...]  # the images taken while the probe moved, as the source delivered them

    @property
    def image_time_s(self) -> FloatArray:
        """(m,) the images' own timestamps (the lag not taken off)."""
        return np.array([image.time_s for image in self.images])


def run_wiggle(
    robot: Robot,
    ultrasound: UltrasoundSource,
    config: WiggleConfig | None = None,
    model: ArmModel | None = None,
    startup_timeout_s: float = 120.0,
) -> WiggleRecording:
    """Drive the wiggle from where the probe rests and record it. The robot must be connected with the probe on
    the skin; the ultrasound source is started here and closed at the end."""
    c = config or WiggleConfig()
    model = model or ArmModel()
    dt_s = robot.control_period_s
    controller = ForceMotionController(model, ContactModel.normal(c.friction_mu), ControllerConfig())
    obs = robot.get_observation()
    T0 = obs.T_world_probe.copy()
    axis = T0[:3, 0].copy()  # the probe's lateral axis at the start
    ref = References(q_rad=obs.q_rad.copy(), R=T0[:3, :3].copy(), force_n=np.zeros(1))
    ref.p_m[:] = T0[:3, 3]
    ref.contact_normal_world[:] = -T0[:3, 2]
    ultrasound.start()
    _wait_ready(ultrasound, startup_timeout_s)
    t_start = obs.time_s
    t_motion = t_start + c.force_ramp_s + c.settle_s
    t_end = t_motion + c.duration_s
    ticks = round((t_end - t_start) / dt_s) + 1
    history = PoseHistory(capacity=ticks + 16)
    times: list[float] = []
    lateral: list[float] = []
    force: list[float] = []
    images: list[UltrasoundImage] = []
    poses = np.empty((ticks, 4, 4))
    w = 2 * math.pi * c.frequency_hz
    try:
        for k in range(ticks):
            obs = robot.get_observation()
            t = obs.time_s
            ramp = min(max((t - t_start) / c.force_ramp_s, 0.0), 1.0)
            ref.force_n[0] = c.force_n * (3 * ramp**2 - 2 * ramp**3)
            tau = max(t - t_motion, 0.0)
            moving = t >= t_motion
            ref.p_m[:] = T0[:3, 3] + axis * (c.amplitude_mm * 1e-3 * math.sin(w * tau))
            ref.dp_m_s[:] = axis * (c.amplitude_mm * 1e-3 * w * math.cos(w * tau) if moving else 0.0)
            ref.ddp_m_s2[:] = axis * (-c.amplitude_mm * 1e-3 * w * w * math.sin(w * tau))
            if t >= t_motion - c.settle_s and obs.pressing_force_n < 0.3 * c.force_n:
                raise CalibrationError(
                    f"the probe presses {obs.pressing_force_n:.1f} N after the force ramp (expected ~{c.force_n} N): "
                    "it is not on the skin; place it on the back over the spine and start again"
                )
            try:
                out = controller.step(obs, ref, dt_s)
            except QpError as error:
                raise CalibrationError(f"the controller failed during the wiggle: {error}") from error
            robot.send_action(out.action)
            history.append(t, obs.T_world_probe, obs.wrench_world)
            times.append(t)
            poses[k] = obs.T_world_probe
            lateral.append(1e3 * float(axis @ (obs.T_world_probe[:3, 3] - T0[:3, 3])))
            force.append(obs.pressing_force_n)
            for image in ultrasound.poll(robot.get_observation().time_s):
                if image.time_s >= t_motion:
                    images.append(image)
    finally:
        ultrasound.close()
    return WiggleRecording(
        poses=history,
        pose_time_s=np.asarray(times),
        T_world_probe=poses[: len(times)],
        probe_lateral_mm=np.asarray(lateral),
        force_n=np.asarray(force),
        images=tuple(images),
    )


def _wait_ready(ultrasound: UltrasoundSource, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not ultrasound.ready():
        if time.monotonic() > deadline:
            raise CalibrationError(f"the ultrasound source did not start within {timeout_s:.0f} s")
        time.sleep(0.05)
