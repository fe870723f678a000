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
preallocated; ``build`` allocates nothing per tick. The arithmetic lives in ``controller.qp.assemble``.

The rigid contact row says what the normal does if the skin pushes with exactly f_c; a soft, moving back does not,
and the difference f_m − f_c (f_m measured) accelerates the tip through the arm's operational-space mobility
J M⁻¹ J_Eᵀ, which at the scan pose turns a push along the probe axis into 1.6 times as much sideways acceleration
(and a tilt) as along the axis. Given f_m (``build(..., normal_force_measured_n=)``), the motion tasks' rows are
written under the measured normal force (Γ takes M⁻¹ J_Eᵀ W_c e₁ f_m, X's normal-force column is zero): the QP then
spends torque holding the lateral position and the orientation against the force actually there, and the force
error moves the probe along the normal only. The contact row is unchanged, so the normal still sees
J_c M⁻¹ J_Eᵀ W_c (f_m − f_c), the force loop's plant as before. Only the measured normal force enters, times the
friction model's W_c: no measured friction force is fed back (the one-tick loop above). The one exception is the
moment about the probe's own axis (``axis_moment_measured_nm``): no contact model has torsion, the wrist's inertia
about that axis is tiny, and without it the skin's few mN·m turned the probe about its axis on far-lateral sweeps
(``controller.qp.assemble``, docs/scan).
"""

from __future__ import annotations

import numpy as np

from controller.dynamics import DynamicsState
from controller.errors import ConfigError
from controller.qp.assemble import AssemblyBuffers, assemble_compiled, assemble_numpy
from controller.qp.contact import ContactModel
from controller.qp.problem import QpProblem
from controller.types import FloatArray

# The most torsion about the probe axis the plan takes from the F/T sensor [N·m]: gel friction (μ ≈ 0.05) at the
# force limit acting at the end of an 80 mm face makes ~0.1 N·m; a reading beyond this is the sensor's, not the skin's.
AXIS_MOMENT_MAX_NM = 0.2


class InverseDynamicsQp:
    def __init__(
        self,
        n: int,
        contact: ContactModel,
        m_motion: int,
        tau_limit_nm: FloatArray,
        force_max_n: float,
        regularization: float = 1e-9,
        compiled: bool = True,
    ) -> None:
        if force_max_n <= 0:
            raise ConfigError(f"force_max_n={force_max_n} N is not allowed; it must be positive")
        self.n, self.contact, self.m = n, contact, m_motion
        self.force_max_n = force_max_n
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
        self.S = np.zeros((m_motion, n))  # the motion tasks' rows, written by the tasks before ``build``
        self.d = np.zeros(m_motion)
        self._normal_tip = np.zeros(3)
        self._w_motion = np.zeros(m_motion)
        self._w_force = np.zeros(n_c)
        # This tick's contact basis (frame E): the contact model's, with the normal column turned onto the surface
        # normal when one is known (``set_normal``).
        self.B_c = np.ascontiguousarray(contact.B_c, dtype=float).copy()
        self._B_c_probe_normal = contact.B_c[:3, 0].copy() if n_c else np.zeros(3)
        self.buffers = AssemblyBuffers.allocate(n, n_c, m_motion, p.H, p.g, p.E, p.e)
        self._assemble = assemble_compiled if compiled else assemble_numpy

    @property
    def X(self) -> FloatArray:
        """(n, n + n_c) q̈ = X u + Γ at the last build (under the measured force, if one was given: then the
        normal column is zero and Γ holds the measured force's part)."""
        return self.buffers.X_T.T

    @property
    def Gamma(self) -> FloatArray:
        return self.buffers.Gamma

    @property
    def W_c(self) -> FloatArray:
        """(6, n_c) the surface's wrench on the probe per unit f_c at the last build, friction included."""
        W_c = self.B_c.copy()
        if self.contact.n_c:
            W_c[:3, 0] += self._friction_last
        return W_c

    def set_normal(self, R_world_tip: FloatArray, normal_world: FloatArray) -> None:
        """Let the normal force act along the surface's outward normal instead of the probe axis.

        On a soft, curved back the tissue pushes along its own normal. If the model assumed the probe axis and the
        probe pitched by θ, the unmodelled tangential component f_n·θ at the tip, 0.16 m below the wrist, would act
        like an inverted pendulum's load (−f_n·L of rotational stiffness) against the orientation task; with the
        surface normal in the model the QP compensates it. A zero vector restores the probe axis.
        """
        if not self.contact.n_c:
            return
        if normal_world[0] == 0.0 and normal_world[1] == 0.0 and normal_world[2] == 0.0:
            self.B_c[:3, 0] = self._B_c_probe_normal
        else:
            np.dot(normal_world, R_world_tip, out=self._normal_tip)  # Rᵀ n
            self.B_c[:3, 0] = self._normal_tip

    def set_weights(self, w_motion: FloatArray, w_force: FloatArray) -> None:
        """Per-row weights W of (11a)."""
        self._w_motion[:] = w_motion
        self._w_force[:] = w_force

    def build(
        self,
        dyn: DynamicsState,
        v_star_motion: FloatArray,
        v_star_force: FloatArray,
        friction_per_n_tip: FloatArray,
        normal_force_measured_n: float | None = None,
        axis_moment_measured_nm: float = 0.0,
    ) -> QpProblem:
        """Assemble H, g, E, e from the model terms and the rows in ``S``/``d`` (written by the tasks).

        ``friction_per_n_tip`` (3,) is −μ ŝ in frame E: the friction force on the probe per newton of normal force.
        ``normal_force_measured_n``: the normal force the F/T sensor measures [N]; given, the motion tasks' rows
        predict the acceleration under it rather than under the commanded one (``controller.qp.assemble``). It is
        clamped to what the QP may command itself, [0, force_max_n]: a reading beyond that (a saturated or faulty
        sensor) must not become a torque. ``axis_moment_measured_nm``: the measured moment about the probe axis
        [N·m], planned under with the normal force (``controller.qp.assemble``); clamped to ±``AXIS_MOMENT_MAX_NM``
        for the same reason.
        """
        self._friction_last = friction_per_n_tip
        measured = normal_force_measured_n is not None and self.contact.n_c > 0
        f_normal_n = 0.0
        if measured:
            f_normal_n = min(max(float(normal_force_measured_n), 0.0), self.force_max_n)  # type: ignore[arg-type]
        m_axis_nm = min(max(float(axis_moment_measured_nm), -AXIS_MOMENT_MAX_NM), AXIS_MOMENT_MAX_NM)
        self._assemble(
            dyn.M_inv,
            dyn.h,
            dyn.J_local,
            dyn.dJdq_local,
            self.B_c,
            friction_per_n_tip,
            self.S,
            self.d,
            v_star_motion,
            self._w_motion,
            v_star_force,
            self._w_force,
            f_normal_n,
            m_axis_nm,
            measured,
            self.regularization,
            self.buffers,
        )
        return self.problem

    def joint_acceleration(self, u: FloatArray) -> FloatArray:
        """q̈ = X u + Γ at the last build."""
        ddq = u @ self.buffers.X_T
        ddq += self.buffers.Gamma
        return ddq
