"""Joint accelerations in, joint position targets out: how the QP drives an arm that takes no torques.

The xArm's servo mode executes only the latest ``set_servo_angle_j`` target, so the targets must be a smooth,
reachable path: q̈ is clipped, integrated (q̇⁺ = q̇ + q̈ dt, q⁺ = q + q̇⁺ dt, the integration the safety filter
assumes), q̇ is clipped and slowed ahead of a joint limit (|q̇| <= sqrt(2 q̈_max d), d the room left), the
target is kept inside the joint range and within ``max_tracking_error_rad`` of the
measured joints (no wind-up when the arm is held back, no jump when it is released).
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
    ) -> None:
        self.dt_s = dt_s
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

    def step(self, ddq_rad_s2: FloatArray, q_measured_rad: FloatArray) -> ServoStep:
        dt, a, v = self.dt_s, self._a, self._v
        ddq_in = np.asarray(ddq_rad_s2, dtype=float)
        if not np.all(np.isfinite(ddq_in)):
            ddq_in = -self._dq / dt  # a NaN command brakes
        ddq = np.clip(ddq_in, -a, a)
        dq = np.clip(self._dq + ddq * dt, -v, v)
        # Brake ahead of the joint range: no faster than what can still stop before the limit.
        room_up = np.maximum(self._hi - self._q, 0.0)
        room_down = np.maximum(self._q - self._lo, 0.0)
        dq = np.clip(dq, -np.sqrt(2.0 * a * room_down), np.sqrt(2.0 * a * room_up))
        q = self._q + dq * dt
        q_meas = np.asarray(q_measured_rad, dtype=float)
        lo = np.maximum(self._lo, q_meas - self._track)
        hi = np.minimum(self._hi, q_meas + self._track)
        held = (q < lo) | (q > hi)
        if held.any():
            q = np.clip(q, lo, hi)
            dq = np.where(held, (q - self._q) / dt, dq)
        applied = (dq - self._dq) / dt
        self._q, self._dq = q, dq
        clipped = bool(held.any()) or not np.allclose(applied, ddq_in, rtol=0.0, atol=1e-9)
        return ServoStep(q.copy(), dq.copy(), applied, clipped)
