"""Orientation task: the third block of (7) with the rotation error e_R of (8)."""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import PdTask, TickContext
from controller.tasks.kernels import orientation_pd
from controller.tasks.layout import GAINS
from controller.types import FloatArray

# Flat indices of the skew part's (2,1), (0,2), (1,0) entries: the vee map of a 3x3 matrix.
_VEE = np.array([7, 2, 3])


def rotation_error(R: FloatArray, R_d: FloatArray) -> FloatArray:
    """e_R of (8): ½ (Rᵀ R_d − R_dᵀ R)^∨, in the current tip frame [rad-like].

    For R_d = R exp(δ^) it equals δ to first order: it points from the current towards the desired
    orientation. (7) subtracts K_R^P e_R; with this sign convention that would push away from R_d, so the
    task adds it (equivalently, it subtracts Lee's e_R = ½ (R_dᵀR − RᵀR_d)^∨ = −e_R).
    """
    E = R.T @ R_d
    return 0.5 * (E - E.T).reshape(-1)[_VEE]


class OrientationTask(PdTask):
    name = "orientation"

    def __init__(
        self,
        kp_per_s2: float | FloatArray,
        kd_per_s: float | FloatArray,
        weight: float,
        gains: FloatArray | None = None,
    ) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.orientation``); a new one if None.
        ``set_impedance`` takes [N·m/rad], [N·m·s/rad] and the apparent inertia [kg·m²]."""
        super().__init__(GAINS.orientation, kp_per_s2, kd_per_s, weight, gains)

    def set_impedance(self, K_P_nm_rad: FloatArray, K_D_nms_rad: FloatArray, apparent_inertia_kgm2: float) -> None:
        super().set_impedance(K_P_nm_rad, K_D_nms_rad, apparent_inertia_kgm2)

    def dim(self, contact: ContactModel) -> int:
        return 3

    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        """ω̇_d − K_D (ω − ω_d) + K_P R e_R, with e_R in world axes (like ω_E): R e_R = ½ (R_d Rᵀ − R R_dᵀ)^∨."""
        r = ctx.ref
        orientation_pd(
            self.K_P,
            self.K_D,
            ctx.obs.T_world_probe[:3, :3],
            r.R,
            ctx.twist_world[3:],
            r.omega_rad_s,
            r.domega_rad_s2,
            out,
        )

    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        S_out[:] = ctx.dyn.J_world[3:]
        d_out[:] = ctx.dyn.dJdq_world[3:]
