"""Contact-force task: the last block of (7), PI regulation of the contact wrench f_c.

f_c is both a task and a QP variable (its rows of A are [0, I], b = 0), so v* is the force the QP should
command: the reference plus P and I corrections from the F/T sensor's measurement.
"""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import Task, TickContext
from controller.tasks.kernels import clamped_pi, wrench_in_basis
from controller.tasks.layout import GAINS, own_view
from controller.types import FloatArray

# Rows of ``ContactForceTask.state``, (3, n_c): what the compiled outer loop writes for this task in one array.
COMMAND, MEASURED, INTEGRAL = 0, 1, 2


class ContactForceTask(Task):
    name = "force"

    def __init__(
        self,
        kp: float,
        ki_per_s: float,
        weight: float,
        integral_limit_n: float = 5.0,
        gains: FloatArray | None = None,
    ) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.force``); a new one if None."""
        super().__init__(weight)
        self.gains = own_view(GAINS.force, gains, "force")  # [K_P [N/N], K_I [1/s], limit of |K_I ∫e| [N]]
        self.kp, self.ki_per_s = kp, ki_per_s
        self.integral_limit_n = integral_limit_n  # anti-windup: |K_I ∫e| is clamped to this [N]
        self.reset()

    @property
    def kp(self) -> float:
        return float(self.gains[0])

    @kp.setter
    def kp(self, value: float) -> None:
        self.gains[0] = value

    @property
    def ki_per_s(self) -> float:
        return float(self.gains[1])

    @ki_per_s.setter
    def ki_per_s(self, value: float) -> None:
        self.gains[1] = value

    @property
    def integral_limit_n(self) -> float:
        return float(self.gains[2])

    @integral_limit_n.setter
    def integral_limit_n(self, value: float) -> None:
        self.gains[2] = value

    def dim(self, contact: ContactModel) -> int:
        return contact.n_c

    def reset(self) -> None:
        self.resize(0)

    def resize(self, n_c: int) -> None:
        """Size the state for ``n_c`` contact directions, zeroed: rows v* (``command``), ``measured``, integral."""
        self.state = np.zeros((3, n_c))
        self.command = self.state[COMMAND]  # the last v* block the compiled outer loop wrote
        self.measured = self.state[MEASURED]  # the last measured f_c, in the contact basis
        self._integral = self.state[INTEGRAL]  # [N·s] per contact direction

    @property
    def integral_ns(self) -> FloatArray:
        return self._integral

    def measure(self, ctx: TickContext) -> FloatArray:
        """f_c measured by the F/T sensor: the world wrench rotated into frame E and projected on B_c."""
        wrench_in_basis(ctx.obs.T_world_probe[:3, :3], ctx.obs.wrench_world, ctx.B_c, self.measured)
        return self.measured

    def integral_limit_ns(self) -> float:
        """The clamp on ∫e [N·s] that keeps |K_I ∫e| within ``integral_limit_n`` (none without an integral gain)."""
        ki = self.ki_per_s
        return self.integral_limit_n / ki if ki > 0 else float("inf")

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        """f_d − K_P e − K_I ∫e, e = f − f_d, with the clamped integral advanced by e dt."""
        if self._integral.shape[0] != ctx.contact.n_c:
            self.resize(ctx.contact.n_c)
        clamped_pi(
            self.kp,
            self.ki_per_s,
            self.integral_limit_ns(),
            self.measure(ctx),
            ctx.ref.force_n,
            ctx.dt_s,
            self._integral,
            out,
        )
