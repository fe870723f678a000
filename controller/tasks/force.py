"""Contact-force task: the last block of (7), PI regulation of the contact wrench f_c.

f_c is both a task and a QP variable (its rows of A are [0, I], b = 0), so v* is the force the QP should
command: the reference plus P and I corrections from the F/T sensor's measurement.
"""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.robots.base import FloatArray
from controller.tasks.base import Task, TickContext


class ContactForceTask(Task):
    name = "force"

    def __init__(self, kp: float, ki_per_s: float, weight: float, integral_limit_n: float = 5.0) -> None:
        super().__init__(weight)
        self.kp, self.ki_per_s = kp, ki_per_s
        self.integral_limit_n = integral_limit_n  # anti-windup: |K_I ∫e| is clamped to this [N]
        self._integral = np.zeros(0)  # [N·s] per contact direction
        self.measured = np.zeros(0)  # the last measured f_c, in the contact basis
        self._wrench_tip = np.zeros(6)

    def dim(self, contact: ContactModel) -> int:
        return contact.n_c

    def reset(self) -> None:
        self._integral = np.zeros(0)

    def measure(self, ctx: TickContext) -> FloatArray:
        """f_c measured by the F/T sensor: the world wrench rotated into frame E and projected on B_c."""
        R = ctx.obs.R_world_probe
        w = ctx.obs.wrench_world
        self._wrench_tip[:3] = R.T @ w[:3]
        self._wrench_tip[3:] = R.T @ w[3:]
        self.measured = ctx.contact.B_c.T @ self._wrench_tip
        return self.measured

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        n_c = ctx.contact.n_c
        if self._integral.shape != (n_c,):
            self._integral = np.zeros(n_c)
        error = self.measure(ctx) - ctx.ref.force_n
        self._integral += error * ctx.dt_s
        if self.ki_per_s > 0:
            limit = self.integral_limit_n / self.ki_per_s
            np.clip(self._integral, -limit, limit, out=self._integral)
        np.subtract(ctx.ref.force_n, self.kp * error, out=out)
        out -= self.ki_per_s * self._integral
