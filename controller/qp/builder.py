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
        self.problem = QpProblem.zeros(self.nu, contact.C.shape[0], n_c)
        self.problem.lb[:n] = -tau_limit_nm
        self.problem.ub[:n] = tau_limit_nm
        if n_c:
            self.problem.lb[n] = 0.0  # the surface only pushes
            self.problem.ub[n] = force_max_n
            self.problem.G[:, n:] = contact.C
        self.regularization = regularization
        self.X = np.zeros((n, self.nu))  # q̈ = X u + Γ
        self.Gamma = np.zeros(n)
        self.J_c = np.zeros((n_c, n))
        self.W_c = contact.B_c.copy()  # (6, n_c) wrench map including friction
        self._JWc = np.zeros((n, n_c))
        self._Minv_JWc = np.zeros((n, n_c))
        self._A = np.zeros((m_motion, self.nu))
        self._b = np.zeros(m_motion)
        self._AW = np.zeros((self.nu, m_motion))
        self._reg = regularization * np.eye(self.nu)

    def build(
        self,
        dyn: DynamicsState,
        S: FloatArray,
        d: FloatArray,
        v_star_motion: FloatArray,
        w_motion: FloatArray,
        v_star_force: FloatArray,
        w_force: FloatArray,
        friction_per_n_tip: FloatArray,
    ) -> QpProblem:
        """S (m, n), d (m,), v*/w for the motion rows; v*/w for the force rows.

        ``friction_per_n_tip`` (3,) is −μ ŝ in frame E: the friction force on the probe per newton of normal force.
        """
        n, p, B_c = self.n, self.problem, self.contact.B_c
        X, Gamma = self.X, self.Gamma
        X[:, :n] = dyn.M_inv
        np.dot(dyn.M_inv, dyn.h, out=Gamma)
        np.negative(Gamma, out=Gamma)
        if self.contact.n_c:
            np.dot(B_c.T, dyn.J_local, out=self.J_c)
            self.W_c[:3, 0] = B_c[:3, 0] + friction_per_n_tip
            np.dot(dyn.J_local.T, self.W_c, out=self._JWc)
            np.dot(dyn.M_inv, self._JWc, out=self._Minv_JWc)
            X[:, n:] = self._Minv_JWc

        A, b, AW = self._A, self._b, self._AW
        np.dot(S, X, out=A)
        np.dot(S, Gamma, out=b)
        b += d
        b -= v_star_motion
        np.multiply(A.T, w_motion, out=AW)
        np.dot(AW, A, out=p.H)
        p.H += self._reg
        np.dot(AW, b, out=p.g)
        if self.contact.n_c:
            p.H[n:, n:] += np.diag(w_force)
            p.g[n:] -= w_force * v_star_force
            np.dot(self.J_c, X, out=p.E)
            np.dot(self.J_c, Gamma, out=p.e)
            p.e += B_c.T @ dyn.dJdq_local
            np.negative(p.e, out=p.e)
        return p

    def joint_acceleration(self, u: FloatArray) -> FloatArray:
        """q̈ = X u + Γ at the last build."""
        return self.X @ u + self.Gamma
