"""Unconstrained-position task: the second block of (7), a PD on the tip position along the free directions.

The error is formed in world axes and projected on the unconstrained linear directions U (the columns of
R_world_tip · B_u); along the constrained direction the force task acts instead.
Gains are accelerations per error, (3, 3) [1/s²] and [1/s]; ``set_impedance`` converts physical stiffness and
damping [N/m], [N·s/m] with the apparent mass the closed loop is given.
"""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.robots.base import FloatArray
from controller.tasks.base import MotionTask, TickContext


class PositionTask(MotionTask):
    name = "position"

    def __init__(self, kp_per_s2: float | FloatArray, kd_per_s: float | FloatArray, weight: float) -> None:
        super().__init__(weight)
        self.K_P = as_gain_matrix(kp_per_s2)  # (3, 3) [1/s²]
        self.K_D = as_gain_matrix(kd_per_s)  # (3, 3) [1/s]
        self._e_p = np.zeros(3)
        self._e_v = np.zeros(3)
        self._a = np.zeros(3)

    def set_impedance(self, K_P_n_m: FloatArray, K_D_n_s_m: FloatArray, apparent_mass_kg: float) -> None:
        np.divide(K_P_n_m, apparent_mass_kg, out=self.K_P)
        np.divide(K_D_n_s_m, apparent_mass_kg, out=self.K_D)

    def dim(self, contact: ContactModel) -> int:
        return contact.n_u_linear

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        r, a = ctx.ref, self._a
        np.subtract(ctx.obs.T_world_probe[:3, 3], r.p_m, out=self._e_p)
        np.subtract(ctx.twist_world[:3], r.dp_m_s, out=self._e_v)
        np.dot(self.K_D, self._e_v, out=a)
        a += self.K_P @ self._e_p
        np.subtract(r.ddp_m_s2, a, out=a)
        np.dot(ctx.U_world.T, a, out=out)

    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        np.dot(ctx.U_world.T, ctx.dyn.J_world[:3], out=S_out)
        np.dot(ctx.U_world.T, ctx.dyn.dJdq_world[:3], out=d_out)


def as_gain_matrix(gain: float | FloatArray) -> FloatArray:
    """A scalar gain becomes an isotropic (3, 3) matrix; a matrix is copied."""
    matrix = np.asarray(gain, dtype=float)
    return matrix * np.eye(3) if matrix.ndim == 0 else matrix.copy()
