"""Orientation task: the third block of (7) with the rotation error e_R of (8)."""

from __future__ import annotations

import numpy as np

from controller.qp.contact import ContactModel
from controller.tasks.base import MotionTask, TickContext
from controller.tasks.kernels import orientation_pd
from controller.tasks.layout import GAINS, own_view
from controller.tasks.position import as_gain_matrix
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


class OrientationTask(MotionTask):
    name = "orientation"

    def __init__(
        self,
        kp_per_s2: float | FloatArray,
        kd_per_s: float | FloatArray,
        weight: float,
        gains: FloatArray | None = None,
    ) -> None:
        """``gains``: this task's block of the controller's gain buffer (``GAINS.orientation``); a new one if None."""
        super().__init__(weight)
        self.gains = own_view(GAINS.orientation, gains, "orientation")  # (2, 3, 3): [K_P [1/s²], K_D [1/s]]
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

    def set_impedance(self, K_P_nm_rad: FloatArray, K_D_nms_rad: FloatArray, apparent_inertia_kgm2: float) -> None:
        np.divide(K_P_nm_rad, apparent_inertia_kgm2, out=self.K_P)
        np.divide(K_D_nms_rad, apparent_inertia_kgm2, out=self.K_D)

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
