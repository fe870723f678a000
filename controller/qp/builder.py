"""Build the QP (13) from the model terms, the tasks' rows and v* (building is separate from solving).

Kinetic friction is the paper's f_u in (4a): f_u = −μ f_n ŝ along the known sliding direction ŝ. It is linear in
the normal force the QP chooses, so it is folded into the contact's wrench map: the surface's wrench on the probe
is W_c f_c with W_c = B_c − μ ŝ e_nᵀ, and the dynamics (11d) read M q̈ + h = τ + J_Eᵀ W_c f_c. (Driving f_u
from the measured force instead closes a one-tick loop through the F/T sensor that oscillates at μ = 0.5.)

With X = [M⁻¹, M⁻¹J_Eᵀ W_c] and Γ = −M⁻¹h the joint acceleration is q̈ = X u + Γ, so each motion task
with measured acceleration S q̈ + d contributes rows A = S X, b = S Γ + d; the force rows are A = [0, I], b = 0.
The objective ‖A u + b − v*‖²_W becomes H = AᵀWA, g = AᵀW(b − v*). The contact constraint
J_c q̈ + J̇_c q̇ = 0 (the paper's (4b)/(11e)/(13) print q̇ and q̈ swapped) becomes E u = e with E = J_c X and
e = −J_c Γ − J̇_c q̇. The cone C f_c <= 0 of (11c) and the bounds of (11b) complete it. All arrays are
preallocated; ``build`` allocates nothing sizeable per tick.
"""

from __future__ import annotations

import numpy as np

from controller.dynamics import DynamicsState
from controller.errors import ConfigError
from controller.qp.contact import ContactModel
from controller.qp.problem import QpProblem
from controller.robots.base import FloatArray


class InverseDynamicsQp:
    def __init__(
        self,
        n: int,
        contact: ContactModel,
        m_motion: int,
        tau_limit_nm: FloatArray,
        force_max_n: float,
        regularization: float = 1e-9,
    ) -> None:
        if force_max_n <= 0:
            raise ConfigError(f"force_max_n={force_max_n} N is not allowed; it must be positive")
        self.n, self.contact, self.m = n, contact, m_motion
        n_c = contact.n_c
        self.nu = n + n_c
        self.problem = p = QpProblem(self.nu, contact.C.shape[0], n_c)
        p.lb[:n] = -tau_limit_nm
        p.ub[:n] = tau_limit_nm
        if n_c:
            p.lb[n] = 0.0  # the surface only pushes
            p.ub[n] = force_max_n
            p.G[:, n:] = contact.C
            p.h[:] = 0.0
        self.regularization = regularization
        m_c = m_motion + n_c
        # Stacked rows [S; J_c]: motion tasks then the contact constraint, so A and E come from one product.
        self.S_ext = np.zeros((m_c, n))
        self.d_ext = np.zeros(m_c)
        # Xᵀ, stored transposed so that both blocks are written in place: q̈ = X u + Γ.
        self.X_T = np.zeros((self.nu, n))
        self.Gamma = np.zeros(n)
        self.W_c = contact.B_c.copy()  # (6, n_c) the surface's wrench on the probe per unit f_c, friction included
        self._B_c_T = np.ascontiguousarray(contact.B_c.T)
        self._B_c_normal_linear = contact.B_c[:3, 0].copy() if n_c else np.zeros(3)
        self._JWc = np.zeros((n, n_c))
        # Objective rows [motion (m); constraint (n_c, weight 0); force (n_c)]: one AᵀWA covers all tasks.
        self._A = np.zeros((m_c + n_c, self.nu))
        self._A[m_c:, n:] = np.eye(n_c)  # the force task selects f_c
        self._b = np.zeros(m_c + n_c)
        self._w = np.zeros(m_c + n_c)
        self._AW = np.zeros((self.nu, m_c + n_c))
        self._H0 = np.eye(self.nu) * regularization
        self._m_c = m_c

    @property
    def S(self) -> FloatArray:
        """(m, n) the motion tasks' rows, written by the tasks before ``build``."""
        return self.S_ext[: self.m]

    @property
    def d(self) -> FloatArray:
        return self.d_ext[: self.m]

    @property
    def X(self) -> FloatArray:
        """(n, n + n_c) q̈ = X u + Γ at the last build."""
        return self.X_T.T

    def set_weights(self, w_motion: FloatArray, w_force: FloatArray) -> None:
        """Per-row weights W of (11a) (the constraint rows carry weight 0: E u = e is a hard constraint)."""
        self._w[: self.m] = w_motion
        self._w[self._m_c :] = w_force

    def build(
        self,
        dyn: DynamicsState,
        v_star_motion: FloatArray,
        v_star_force: FloatArray,
        friction_per_n_tip: FloatArray,
    ) -> QpProblem:
        """Assemble H, g, E, e from the model terms and the rows in ``S``/``d`` (written by the tasks).

        ``friction_per_n_tip`` (3,) is −μ ŝ in frame E: the friction force on the probe per newton of normal force.
        """
        n, m, m_c, p = self.n, self.m, self._m_c, self.problem
        X_T, Gamma, A, b = self.X_T, self.Gamma, self._A, self._b
        X_T[:n] = dyn.M_inv
        np.dot(dyn.M_inv, dyn.h, out=Gamma)
        np.negative(Gamma, out=Gamma)
        if self.contact.n_c:
            np.dot(self._B_c_T, dyn.J_local, out=self.S_ext[m:])  # J_c
            np.dot(self._B_c_T, dyn.dJdq_local, out=self.d_ext[m:])  # J̇_c q̇
            np.add(self._B_c_normal_linear, friction_per_n_tip, out=self.W_c[:3, 0])
            np.dot(dyn.J_local.T, self.W_c, out=self._JWc)
            np.dot(self._JWc.T, dyn.M_inv, out=X_T[n:])  # (M⁻¹ J_Eᵀ W_c)ᵀ, M⁻¹ symmetric
        np.dot(self.S_ext, X_T.T, out=A[:m_c])
        np.dot(self.S_ext, Gamma, out=b[:m_c])
        b[:m_c] += self.d_ext
        b[:m] -= v_star_motion
        np.negative(v_star_force, out=b[m_c:])
        np.multiply(A.T, self._w, out=self._AW)
        np.dot(self._AW, A, out=p.H)
        p.H += self._H0
        np.dot(self._AW, b, out=p.g)
        if self.contact.n_c:
            p.E[:] = A[m:m_c]
            np.negative(b[m:m_c], out=p.e)
            p.equalities_written()
        return p

    def joint_acceleration(self, u: FloatArray) -> FloatArray:
        """q̈ = X u + Γ at the last build."""
        ddq = u @ self.X_T
        ddq += self.Gamma
        return ddq
