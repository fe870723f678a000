"""Minimum-jerk pose trajectories for the free-space phases (approach, lift-off, retract)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controller.types import FloatArray


@dataclass(frozen=True)
class PoseSample:
    p_m: FloatArray
    dp_m_s: FloatArray
    ddp_m_s2: FloatArray
    R: FloatArray
    omega_rad_s: FloatArray
    domega_rad_s2: FloatArray


class MinJerkPose:
    """Position along a straight line and orientation about one axis, both with the s(τ) = 10τ³ − 15τ⁴ + 6τ⁵
    time law, so velocity and acceleration start and end at zero."""

    def __init__(self, p0_m: FloatArray, R0: FloatArray, p1_m: FloatArray, R1: FloatArray, duration_s: float) -> None:
        self.p0, self.delta = np.asarray(p0_m, float), np.asarray(p1_m, float) - np.asarray(p0_m, float)
        self.R0 = np.asarray(R0, float)
        self.axis_angle = pin.log3(self.R0.T @ np.asarray(R1, float))  # body-frame rotation vector
        self.duration_s = max(float(duration_s), 1e-3)

    @classmethod
    def with_speed(
        cls, p0_m: FloatArray, R0: FloatArray, p1_m: FloatArray, R1: FloatArray, speed_m_s: float, omega_rad_s: float
    ) -> MinJerkPose:
        """Duration so that the peak speed (1.875 × mean) stays within ``speed_m_s`` and ``omega_rad_s``."""
        distance = float(np.linalg.norm(np.asarray(p1_m) - np.asarray(p0_m)))
        angle = float(np.linalg.norm(pin.log3(np.asarray(R0).T @ np.asarray(R1))))
        duration = 1.875 * max(distance / speed_m_s, angle / omega_rad_s, 0.2)
        return cls(p0_m, R0, p1_m, R1, duration)

    def at(self, t_s: float) -> PoseSample:
        T = self.duration_s
        tau = min(max(t_s / T, 0.0), 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T if 0 < tau < 1 else 0.0
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2 if 0 < tau < 1 else 0.0
        R = self.R0 @ pin.exp3(s * self.axis_angle)
        omega_world = self.R0 @ self.axis_angle  # the rotation axis is fixed in the world along the way
        return PoseSample(
            p_m=self.p0 + s * self.delta,
            dp_m_s=ds * self.delta,
            ddp_m_s2=dds * self.delta,
            R=R,
            omega_rad_s=ds * omega_world,
            domega_rad_s2=dds * omega_world,
        )

    def done(self, t_s: float) -> bool:
        return t_s >= self.duration_s
