"""Unconstrained-position task: the second block of (7), a PD on the tip position along the free directions.

The error is formed in world axes and projected on the unconstrained linear directions U (the columns of
R_world_tip · B_u); along the constrained direction the force task acts instead.
Gains are accelerations per error, (3, 3) [1/s²] and [1/s]; ``set_impedance`` converts physical stiffness and
damping [N/m], [N·s/m] with the apparent mass the closed loop is given.
"""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import MotionTask, TickContext
from controller.tasks.kernels import projected_pd, projected_rows
from controller.tasks.layout import GAINS, own_view
from controller.types import FloatArray


class PositionTask(MotionTask):
    name = "position"

    def __init__(
        self,
        kp_per_s2: float | FloatArray,
        kd_per_s: float | FloatArray,
        weight: float,
        gains: FloatArray | None = None,
    ) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.position``); a new one if None."""
        super().__init__(weight)
        self.gains = own_view(GAINS.position, gains, "position")  # (2, 3, 3): [K_P [1/s²], K_D [1/s]]
        self._K_P, self._K_D = self.gains[0], self.gains[1]  # views, made once: the task path reads them every tick
        self.K_P, self.K_D = as_gain_matrix(kp_per_s2), as_gain_matrix(kd_per_s)

    @property
    def K_P(self) -> FloatArray:
        """(3, 3) [1/s²], a view of ``gains``: change it in place or assign it (the values are copied)."""
        return self._K_P

    @K_P.setter
    def K_P(self, value: FloatArray) -> None:
        self._K_P[:] = value

    @property
    def K_D(self) -> FloatArray:
        """(3, 3) [1/s], a view of ``gains``."""
        return self._K_D

    @K_D.setter
    def K_D(self, value: FloatArray) -> None:
        self._K_D[:] = value

    def set_impedance(self, K_P_n_m: FloatArray, K_D_n_s_m: FloatArray, apparent_mass_kg: float) -> None:
        np.divide(K_P_n_m, apparent_mass_kg, out=self.K_P)
        np.divide(K_D_n_s_m, apparent_mass_kg, out=self.K_D)

    def dim(self, contact: ContactModel) -> int:
        return contact.n_u_linear

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        """Uᵀ (p̈_d − K_D (ṗ − ṗ_d) − K_P (p − p_d))."""
        r = ctx.ref
        projected_pd(
            self.K_P,
            self.K_D,
            ctx.obs.T_world_probe[:3, 3],
            r.p_m,
            ctx.twist_world,
            r.dp_m_s,
            r.ddp_m_s2,
            ctx.U_world,
            out,
        )

    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        """S = Uᵀ J_lin, d = Uᵀ (J̇q̇)_lin (classical acceleration of the tip, world axes)."""
        projected_rows(ctx.U_world, ctx.dyn.J_world, ctx.dyn.dJdq_world, S_out, d_out)


def as_gain_matrix(gain: float | FloatArray) -> FloatArray:
    """A scalar gain becomes an isotropic (3, 3) matrix; a matrix is copied."""
    matrix = np.asarray(gain, dtype=float)
    return matrix * np.eye(3) if matrix.ndim == 0 else matrix.copy()
