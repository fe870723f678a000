"""Contact-force task: the last block of (7), PI regulation of the contact wrench f_c.

f_c is both a task and a QP variable (its rows of A are [0, I], b = 0), so v* is the force the QP should
command: the reference plus P and I corrections from the F/T sensor's measurement.
"""

from __future__ import annotations

import math

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import Task, TickContext
from controller.tasks.kernels import wrench_in_basis
from controller.types import FloatArray


class ContactForceTask(Task):
    name = "force"

    def __init__(self, kp: float, ki_per_s: float, weight: float, integral_limit_n: float = 5.0) -> None:
        super().__init__(weight)
        self.kp, self.ki_per_s = kp, ki_per_s
        self.integral_limit_n = integral_limit_n  # anti-windup: |K_I ∫e| is clamped to this [N]
        self.reset()

    def dim(self, contact: ContactModel) -> int:
        return contact.n_c

    def reset(self) -> None:
        self.resize(0)

    def resize(self, n_c: int) -> None:
        """Size the integrator and the measurement for ``n_c`` contact directions, zeroed."""
        self._integral = np.zeros(n_c)  # [N·s] per contact direction
        self.measured = np.zeros(n_c)  # the last measured f_c, in the contact basis

    @property
    def integral_ns(self) -> FloatArray:
        return self._integral

    def measure(self, ctx: TickContext) -> FloatArray:
        """f_c measured by the F/T sensor: the world wrench rotated into frame E and projected on B_c."""
        wrench_in_basis(ctx.obs.T_world_probe[:3, :3], ctx.obs.wrench_world, ctx.B_c, self.measured)
        return self.measured

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        n_c = ctx.contact.n_c
        if self._integral.shape[0] != n_c:
            self.resize(n_c)
        measured, reference, integral = self.measure(ctx), ctx.ref.force_n, self._integral
        kp, ki, dt = self.kp, self.ki_per_s, ctx.dt_s
        limit = self.integral_limit_n / ki if ki > 0 else math.inf
        # n_c <= 3: scalar arithmetic is several times cheaper than numpy calls on 1–3 element arrays.
        for i in range(n_c):
            f_d = float(reference[i])
            error = float(measured[i]) - f_d
            accumulated = min(limit, max(-limit, float(integral[i]) + error * dt))
            integral[i] = accumulated
            out[i] = f_d - kp * error - ki * accumulated
