"""Unconstrained-position task: the second block of (7), a PD on the tip position along the free directions.

The error is formed in world axes and projected on the unconstrained linear directions U (the columns of
R_world_tip · B_u); along the constrained direction the force task acts instead.
Gains are accelerations per error, (3, 3) [1/s²] and [1/s]; ``set_impedance`` converts physical stiffness and
damping [N/m], [N·s/m] with the apparent mass the closed loop is given.
"""

from __future__ import annotations

from controller.qp.contact import ContactModel
from controller.tasks.base import PdTask, TickContext
from controller.tasks.kernels import projected_pd, projected_rows
from controller.tasks.layout import GAINS
from controller.types import FloatArray


class PositionTask(PdTask):
    name = "position"

    def __init__(
        self,
        kp_per_s2: float | FloatArray,
        kd_per_s: float | FloatArray,
        weight: float,
        gains: FloatArray | None = None,
    ) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.position``); a new one if None.
        ``set_impedance`` takes [N/m], [N·s/m] and the apparent mass [kg]."""
        super().__init__(GAINS.position, kp_per_s2, kd_per_s, weight, gains)

    def set_impedance(self, K_P_n_m: FloatArray, K_D_n_s_m: FloatArray, apparent_mass_kg: float) -> None:
        super().set_impedance(K_P_n_m, K_D_n_s_m, apparent_mass_kg)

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
