"""Posture task: the first block of (7), joint-space PD about a reference configuration."""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import MotionTask, TickContext
from controller.tasks.kernels import joint_pd
from controller.tasks.layout import GAINS, own_view
from controller.types import FloatArray


class PostureTask(MotionTask):
    name = "posture"
    jacobian_is_constant = True  # S = I, d = 0: the task is q̈ itself

    def __init__(self, kp_per_s2: float, kd_per_s: float, weight: float, gains: FloatArray | None = None) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.posture``); a new one if None."""
        super().__init__(weight)
        self.gains = own_view(GAINS.posture, gains, "posture")  # [K_P [1/s²], K_D [1/s]]
        self.kp_per_s2, self.kd_per_s = kp_per_s2, kd_per_s

    @property
    def kp_per_s2(self) -> float:
        return float(self.gains[0])

    @kp_per_s2.setter
    def kp_per_s2(self, value: float) -> None:
        self.gains[0] = value

    @property
    def kd_per_s(self) -> float:
        return float(self.gains[1])

    @kd_per_s.setter
    def kd_per_s(self, value: float) -> None:
        self.gains[1] = value

    def dim(self, contact: ContactModel) -> int:
        return 6

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        """q̈_d + K_D (q̇_d − q̇) − K_P (q − q_d)."""
        r, o = ctx.ref, ctx.obs
        joint_pd(self.kp_per_s2, self.kd_per_s, o.q_rad, r.q_rad, o.dq_rad_s, r.dq_rad_s, r.ddq_rad_s2, out)

    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        S_out[:] = np.eye(S_out.shape[0])
        d_out[:] = 0.0
