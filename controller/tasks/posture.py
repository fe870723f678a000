"""Posture task: the first block of (7), joint-space PD about a reference configuration."""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import MotionTask, TickContext
from controller.types import FloatArray


class PostureTask(MotionTask):
    name = "posture"
    jacobian_is_constant = True  # S = I, d = 0: the task is q̈ itself

    def __init__(self, kp_per_s2: float, kd_per_s: float, weight: float) -> None:
        super().__init__(weight)
        self.kp_per_s2, self.kd_per_s = kp_per_s2, kd_per_s

    def dim(self, contact: ContactModel) -> int:
        return 6

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        r, o = ctx.ref, ctx.obs
        np.subtract(r.dq_rad_s, o.dq_rad_s, out=out)
        out *= self.kd_per_s
        out += r.ddq_rad_s2
        if self.kp_per_s2:
            out -= self.kp_per_s2 * (o.q_rad - r.q_rad)

    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        S_out[:] = np.eye(S_out.shape[0])
        d_out[:] = 0.0
