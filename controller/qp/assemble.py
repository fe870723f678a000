"""The arithmetic of building the QP (13), twice: a readable numpy reference and a compiled kernel.

Both compute, from the model terms, the motion tasks' rows (S, d), v*, the weights and the friction model:

    J_c = B_cᵀ J_E,   J̇_c q̇ = B_cᵀ J̇_E q̇,   W_c = B_c − μ ŝ e_nᵀ (friction folded into the wrench map)
    X = [M⁻¹, M⁻¹ J_Eᵀ W_c],   Γ = −M⁻¹ h,   q̈ = X u + Γ
    E = J_c X,   e = −(J_c Γ + J̇_c q̇)
    with a measured normal force f_m (``f_normal_n``): Γ ← Γ + M⁻¹ J_Eᵀ W_c e₁ f_m and X's normal column ← 0,
        and the measured moment about the probe axis m_z (``m_axis_nm``): Γ ← Γ + M⁻¹ J_Eᵀ e₆ m_z
    A = S X,   b = S Γ + d − v*
    H = Aᵀ W A + diag(0, w_f) + ε I,   g = Aᵀ W b − [0; w_f v*_f]

The contact row E u = e is the same either way. With f_m the motion tasks' rows predict the acceleration under the
normal force the skin applies now (the F/T reading) instead of under the one the QP commands: the QP then chooses
the torque that holds the probe's lateral position and orientation against that force, while along the normal the
acceleration is J_c M⁻¹ J_Eᵀ W_c (f_m − f_c), the force error through the arm's own mobility (what the contact row
leaves the normal with when the skin does not push with exactly f_c). Without f_m a force error also accelerates the
tip sideways and tips it (the operational-space inertia couples them; ``controller.qp.builder`` has numbers). The
face contact's moments stay as commanded.

The moment about the probe's own axis is nobody's: the contact model has no torsion, and the wrist's inertia about
that axis is so small (~5·10⁻⁴ kg·m²) that the skin's few mN·m of torsion (friction over a face pressed off-centre)
would need 15–20 rad/s² of the orientation task's acceleration just to stand still, which the command filter's
joint-acceleration limit (20 rad/s²) then clips: the probe turned about its axis on far-lateral sweeps (docs/scan).
With m_z in Γ the QP pays for it in torque and asks the joints only for the acceleration the task wants.

Why two: each numpy call on these 6–12 element arrays costs ~0.7 µs of interpreter overhead and the assembly
needs about twenty of them (~15 µs), a third of the 50 µs tick budget; the numba kernel does the same ~1,500
multiply-adds in ~2 µs. The numpy version is the specification; tests/controller/qp/test_assemble.py holds the
kernel to it at 1e-12. Scratch buffers are passed in, so the kernel allocates nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from controller.types import FloatArray


@dataclass
class AssemblyBuffers:
    """Outputs and scratch of one assembly, sized for (n, n_c, m); reused every tick."""

    X_T: FloatArray  # (n + n_c, n) Xᵀ
    Gamma: FloatArray  # (n,)
    H: FloatArray  # (nu, nu)
    g: FloatArray  # (nu,)
    E: FloatArray  # (n_c, nu)
    e: FloatArray  # (n_c,)
    J_c: FloatArray  # (n_c, n) scratch
    dJdq_c: FloatArray  # (n_c,) scratch
    JW_T: FloatArray  # (n_c, n) scratch: (J_Eᵀ W_c)ᵀ
    A: FloatArray  # (m, nu) scratch
    b: FloatArray  # (m,) scratch

    @classmethod
    def allocate(
        cls, n: int, n_c: int, m: int, H: FloatArray, g: FloatArray, E: FloatArray, e: FloatArray
    ) -> AssemblyBuffers:
        """H, g, E, e are the QP problem's own (views of its packed storage)."""
        nu = n + n_c
        return cls(
            X_T=np.zeros((nu, n)),
            Gamma=np.zeros(n),
            H=H,
            g=g,
            E=E,
            e=e,
            J_c=np.zeros((n_c, n)),
            dJdq_c=np.zeros(n_c),
            JW_T=np.zeros((n_c, n)),
            A=np.zeros((m, nu)),
            b=np.zeros(m),
        )


def assemble_numpy(
    M_inv: FloatArray,
    h: FloatArray,
    J_local: FloatArray,
    dJdq_local: FloatArray,
    B_c: FloatArray,
    friction_per_n: FloatArray,
    S: FloatArray,
    d: FloatArray,
    v_motion: FloatArray,
    w_motion: FloatArray,
    v_force: FloatArray,
    w_force: FloatArray,
    f_normal_n: float,
    m_axis_nm: float,
    measured: bool,
    regularization: float,
    out: AssemblyBuffers,
) -> None:
    """The reference implementation (see the module docstring for the equations). ``f_normal_n`` is the measured
    normal force [N] and ``m_axis_nm`` the measured moment about the probe axis z_E [N·m]; they are used only when
    ``measured`` is true."""
    n, n_c = M_inv.shape[0], B_c.shape[1]
    W_c = B_c.copy()
    if n_c:
        W_c[:3, 0] += friction_per_n
    J_c = B_c.T @ J_local
    X = np.hstack([M_inv, M_inv @ J_local.T @ W_c])
    Gamma = -M_inv @ h
    out.E[:] = J_c @ X
    out.e[:] = -(J_c @ Gamma + B_c.T @ dJdq_local)
    if measured and n_c:
        Gamma = Gamma + X[:, n] * f_normal_n + M_inv @ J_local[5] * m_axis_nm
        X[:, n] = 0.0
    A = S @ X
    b = S @ Gamma + d - v_motion
    H = (A.T * w_motion) @ A + regularization * np.eye(n + n_c)
    g = (A.T * w_motion) @ b
    H[n:, n:] += np.diag(w_force)
    g[n:] -= w_force * v_force
    out.X_T[:] = X.T
    out.Gamma[:] = Gamma
    out.H[:] = H
    out.g[:] = g


@numba.njit(cache=True)
def _assemble_kernel(
    M_inv: FloatArray,
    h: FloatArray,
    J_local: FloatArray,
    dJdq_local: FloatArray,
    B_c: FloatArray,
    fric: FloatArray,
    S: FloatArray,
    d: FloatArray,
    v_m: FloatArray,
    w_m: FloatArray,
    v_f: FloatArray,
    w_f: FloatArray,
    f_m: float,
    m_a: float,
    measured: bool,
    reg: float,
    X_T: FloatArray,
    Gamma: FloatArray,
    H: FloatArray,
    g: FloatArray,
    E: FloatArray,
    e: FloatArray,
    J_c: FloatArray,
    dJdq_c: FloatArray,
    JW_T: FloatArray,
    A: FloatArray,
    b: FloatArray,
) -> None:
    n = M_inv.shape[0]
    n_c = B_c.shape[1]
    nu = n + n_c
    m = S.shape[0]
    for k in range(n_c):  # J_c, J̇_c q̇ and (J_Eᵀ W_c)ᵀ
        for j in range(n):
            s = 0.0
            for i in range(6):
                s += B_c[i, k] * J_local[i, j]
            J_c[k, j] = s
            if k == 0:
                for i in range(3):
                    s += fric[i] * J_local[i, j]
            JW_T[k, j] = s
        s = 0.0
        for i in range(6):
            s += B_c[i, k] * dJdq_local[i]
        dJdq_c[k] = s
    for i in range(n):  # Xᵀ = [M⁻¹; (M⁻¹ J_Eᵀ W_c)ᵀ] (M⁻¹ symmetric) and Γ = −M⁻¹ h
        s = 0.0
        for j in range(n):
            X_T[i, j] = M_inv[i, j]
            s += M_inv[i, j] * h[j]
        Gamma[i] = -s
    for k in range(n_c):
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += JW_T[k, i] * M_inv[i, j]
            X_T[n + k, j] = s
    for k in range(n_c):  # the constraint E u = e, from the commanded-force X and Γ
        for c in range(nu):
            s = 0.0
            for i in range(n):
                s += J_c[k, i] * X_T[c, i]
            E[k, c] = s
        s = 0.0
        for i in range(n):
            s += J_c[k, i] * Gamma[i]
        e[k] = -(s + dJdq_c[k])
    if measured and n_c:  # the motion rows under the measured normal force: Γ += M⁻¹ J_Eᵀ W_c e₁ f_m, X's column 0
        for j in range(n):  # and the measured moment about the probe axis: Γ += M⁻¹ J_Eᵀ e₆ m_z
            s = 0.0
            for i in range(n):
                s += M_inv[j, i] * J_local[5, i]
            Gamma[j] += X_T[n, j] * f_m + s * m_a
            X_T[n, j] = 0.0
    for r in range(m):  # A = S X, b = S Γ + d − v*
        for c in range(nu):
            s = 0.0
            for i in range(n):
                s += S[r, i] * X_T[c, i]
            A[r, c] = s
        s = 0.0
        for i in range(n):
            s += S[r, i] * Gamma[i]
        b[r] = s + d[r] - v_m[r]
    for a in range(nu):  # H = AᵀWA + εI, g = AᵀWb
        for c in range(a, nu):
            s = 0.0
            for r in range(m):
                s += A[r, a] * w_m[r] * A[r, c]
            H[a, c] = s
            H[c, a] = s
        H[a, a] += reg
        s = 0.0
        for r in range(m):
            s += A[r, a] * w_m[r] * b[r]
        g[a] = s
    for k in range(n_c):  # the force rows [0, I]
        H[n + k, n + k] += w_f[k]
        g[n + k] -= w_f[k] * v_f[k]


def assemble_compiled(
    M_inv: FloatArray,
    h: FloatArray,
    J_local: FloatArray,
    dJdq_local: FloatArray,
    B_c: FloatArray,
    friction_per_n: FloatArray,
    S: FloatArray,
    d: FloatArray,
    v_motion: FloatArray,
    w_motion: FloatArray,
    v_force: FloatArray,
    w_force: FloatArray,
    f_normal_n: float,
    m_axis_nm: float,
    measured: bool,
    regularization: float,
    out: AssemblyBuffers,
) -> None:
    """The compiled kernel; same arguments and results as ``assemble_numpy``."""
    _assemble_kernel(
        M_inv,
        h,
        J_local,
        dJdq_local,
        B_c,
        friction_per_n,
        S,
        d,
        v_motion,
        w_motion,
        v_force,
        w_force,
        float(f_normal_n),
        float(m_axis_nm),
        bool(measured),
        regularization,
        out.X_T,
        out.Gamma,
        out.H,
        out.g,
        out.E,
        out.e,
        out.J_c,
        out.dJdq_c,
        out.JW_T,
        out.A,
        out.b,
    )


@numba.njit(cache=True)
def friction_per_newton(R: FloatArray, sliding_dir_world: FloatArray, mu: float, out: FloatArray) -> None:
    """out = −μ ŝ in frame E: ŝ the sliding direction projected on the face plane (x_E, y_E), normalised.

    This is the paper's f_u of (4a) per newton of normal force (kinetic friction opposing the known sliding).
    """
    x = R[0, 0] * sliding_dir_world[0] + R[1, 0] * sliding_dir_world[1] + R[2, 0] * sliding_dir_world[2]
    y = R[0, 1] * sliding_dir_world[0] + R[1, 1] * sliding_dir_world[1] + R[2, 1] * sliding_dir_world[2]
    norm = (x * x + y * y) ** 0.5
    scale = -mu / norm if norm > 1e-12 and mu > 0.0 else 0.0
    out[0] = scale * x
    out[1] = scale * y
    out[2] = 0.0
