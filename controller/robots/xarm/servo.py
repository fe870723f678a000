"""Joint accelerations in, joint position targets out: how the QP drives an arm that takes no torques.

The xArm's servo mode executes only the latest ``set_servo_angle_j`` target, so the targets must be a smooth,
reachable path: q̈ is clipped, integrated (q̇⁺ = q̇ + q̈ dt, the velocity step the safety filter assumes, dt the
nominal servo period), q̇ is clipped and slowed ahead of a joint limit (|q̇| <= sqrt(2 q̈_max d), d the room left), the
target is kept inside the joint range and within ``max_tracking_error_rad`` of the
measured joints (no wind-up when the arm is held back, no jump when it is released).

The position advances by the time that really passed since the last target (q⁺ = q + q̇⁺ Δt, Δt clipped to
``max_step_periods`` periods): the box executes each target on its own clock, so a target that advanced one
nominal period after a tick that took two would move the arm at half the commanded speed. The controller, seeing
the arm slower than commanded, then asked for more, the commanded velocity wound up past the speed cap the
safety filter had checked, and the next few quick ticks ran the arm at that velocity (the 18–33 mm/s probe-speed
stops of the first scans through the double, docs/xarm.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ServoStep:
    q_target_rad: FloatArray  # (n,) what is streamed
    dq_target_rad_s: FloatArray  # (n,)
    ddq_applied_rad_s2: FloatArray  # (n,) the acceleration actually integrated
    clipped: bool


class ServoIntegrator:
    def __init__(
        self,
        dt_s: float,
        dq_max_rad_s: float,
        ddq_max_rad_s2: float,
        joint_limits_rad: tuple[tuple[float, float], ...],
        max_tracking_error_rad: float,
        max_step_periods: float = 3.0,
    ) -> None:
        self.dt_s = dt_s
        self.max_step_s = max_step_periods * dt_s
        self._v, self._a, self._track = dq_max_rad_s, ddq_max_rad_s2, max_tracking_error_rad
        limits = np.asarray(joint_limits_rad, dtype=float)
        self._lo, self._hi = limits[:, 0], limits[:, 1]
        self._q = np.zeros(len(limits))
        self._dq = np.zeros(len(limits))

    def reset(self, q_measured_rad: FloatArray) -> None:
        """Start from rest at the measured joints (after connect, teach mode or a fault reset)."""
        self._q = np.clip(np.asarray(q_measured_rad, dtype=float), self._lo, self._hi)
        self._dq = np.zeros_like(self._q)

    @property
    def q_target_rad(self) -> FloatArray:
        return self._q.copy()

    @property
    def dq_target_rad_s(self) -> FloatArray:
        return self._dq.copy()

    def step(self, ddq_rad_s2: FloatArray, q_measured_rad: FloatArray, elapsed_s: float | None = None) -> ServoStep:
        """``elapsed_s``: wall time since the previous target (None: one nominal period). Longer than
        ``max_step_periods`` periods counts as that: the arm lost the time rather than jumping to catch up."""
        dt, a, v = self.dt_s, self._a, self._v
        step_s = dt if elapsed_s is None else min(max(float(elapsed_s), 0.0), self.max_step_s)
        ddq_in = np.asarray(ddq_rad_s2, dtype=float)
        if not np.all(np.isfinite(ddq_in)):
            ddq_in = -self._dq / dt  # a NaN command brakes
        ddq = np.clip(ddq_in, -a, a)
        dq = np.clip(self._dq + ddq * dt, -v, v)
        # Brake ahead of the joint range: no faster than what can still stop before the limit.
        room_up = np.maximum(self._hi - self._q, 0.0)
        room_down = np.maximum(self._q - self._lo, 0.0)
        dq = np.clip(dq, -np.sqrt(2.0 * a * room_down), np.sqrt(2.0 * a * room_up))
        q = self._q + dq * step_s
        q_meas = np.asarray(q_measured_rad, dtype=float)
        lo = np.maximum(self._lo, q_meas - self._track)
        hi = np.minimum(self._hi, q_meas + self._track)
        held = (q < lo) | (q > hi)
        if held.any():
            q = np.clip(q, lo, hi)
            dq = np.where(held, (q - self._q) / max(step_s, dt), dq)
        applied = (dq - self._dq) / dt
        self._q, self._dq = q, dq
        clipped = bool(held.any()) or not np.allclose(applied, ddq_in, rtol=0.0, atol=1e-9)
        return ServoStep(q.copy(), dq.copy(), applied, clipped)
