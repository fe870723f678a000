"""Which directions the contact constrains, the wrench basis B_c, its complement B_u and the cone C f_c <= 0.

Everything is in the probe-tip frame E (z along the probe axis, into the surface; x along the 80 mm aperture;
y along the 15 mm elevation). Wrenches are ``[force; moment]`` [N; N·m] exerted BY the surface ON the probe.

Two contact models are provided:

* ``normal``: n_c = 1. B_c = -e_z, so f_c = f_n [N] is the pressing force (the surface pushes back along -z).
  The probe's tangential motion (x, y) is unconstrained and its orientation stays with the orientation task.
* ``face``: n_c = 3. The flat 80 mm x 15 mm face in full contact also transmits the two tilting moments
  f_c = [f_n, m_x, m_y] [N, N·m, N·m]. C f_c <= 0 is then the face's linearised contact-wrench cone: f_n >= 0 and
  the centre of pressure stays inside the face, |m_x| <= f_n·w_y/2, |m_y| <= f_n·w_x/2.

Friction is not a constraint force here: the probe slides, so kinetic friction acts along the unconstrained
directions as the paper's f_u in (4a), f_u = -μ f_n ŝ with ŝ the known sliding direction (unit, tip frame) and
μ the probe–surface friction coefficient [-].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.errors import ConfigError
from controller.types import FloatArray

FACE_X_M = 0.080  # probe aperture
FACE_Y_M = 0.015  # probe elevation


@dataclass(frozen=True)
class ContactModel:
    name: str
    B_c: FloatArray  # (6, n_c) constrained wrench directions in frame E
    B_u_linear: FloatArray  # (3, n_ul) unconstrained linear directions in frame E (the p_u task)
    C: FloatArray  # (n_cone, n_c) C f_c <= 0
    friction_mu: float = 0.0

    @property
    def n_c(self) -> int:
        return int(self.B_c.shape[1])

    @property
    def n_u_linear(self) -> int:
        return int(self.B_u_linear.shape[1])

    @classmethod
    def free(cls) -> ContactModel:
        """No contact: every direction is free (approach and retract)."""
        return cls("free", np.zeros((6, 0)), np.eye(3), np.zeros((0, 0)))

    @classmethod
    def normal(cls, friction_mu: float = 0.0) -> ContactModel:
        _check_mu(friction_mu)
        B_c = np.zeros((6, 1))
        B_c[2, 0] = -1.0
        return cls("normal", B_c, np.eye(3)[:, :2], np.array([[-1.0]]), friction_mu)

    @classmethod
    def face(cls, friction_mu: float = 0.0, face_x_m: float = FACE_X_M, face_y_m: float = FACE_Y_M) -> ContactModel:
        _check_mu(friction_mu)
        B_c = np.zeros((6, 3))
        B_c[2, 0] = -1.0  # normal force, pushing the probe back
        B_c[3, 1] = 1.0  # moment about x_E (pressure varying along y, the 15 mm side)
        B_c[4, 2] = 1.0  # moment about y_E (pressure varying along x, the 80 mm side)
        half_y, half_x = face_y_m / 2, face_x_m / 2
        C = np.array(
            [
                [-1.0, 0.0, 0.0],
                [-half_y, 1.0, 0.0],
                [-half_y, -1.0, 0.0],
                [-half_x, 0.0, 1.0],
                [-half_x, 0.0, -1.0],
            ]
        )
        return cls("face", B_c, np.eye(3)[:, :2], C, friction_mu)


def _check_mu(mu: float) -> None:
    if not (0.0 <= mu <= 2.0) or not np.isfinite(mu):
        raise ConfigError(f"friction coefficient μ={mu} is not allowed; use 0 <= μ <= 2")
