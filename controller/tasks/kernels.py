"""Compiled arithmetic of the tasks' v* and rows (numba).

Each task is a few 3-vector and 3x3 products; as numpy calls that is ~0.7 µs of interpreter overhead per product
and ~15 µs per tick for all tasks, against a 50 µs tick budget. These kernels do the same arithmetic in one call
each; the task classes keep the structure (one class per task, (7) block by block) and call them.
The formulas are stated beside each kernel and checked in tests/controller/tasks.
"""

from __future__ import annotations

import numba

from controller.types import FloatArray


@numba.njit(cache=True)
def projected_pd(
    K_P: FloatArray,
    K_D: FloatArray,
    p: FloatArray,
    p_d: FloatArray,
    v: FloatArray,
    v_d: FloatArray,
    a_d: FloatArray,
    U: FloatArray,
    out: FloatArray,
) -> None:
    """out = Uᵀ (a_d − K_D P (v − v_d) − K_P P (p − p_d)), P = U Uᵀ; U (3, k) free directions (orthonormal
    columns), gains (3, 3).

    The errors are projected on the free directions before the gains act: along the constrained direction the force
    task rules, and the probe sits below its surface reference by the tissue's indentation. A learned stiffness is
    anisotropic in world axes; applied to the whole error, its normal–tangential terms turned that indentation into a
    tangential push (K_un e_n), which jumped when the gains switched from the isotropic default at the start of the
    sweep and moved with the indentation along it: a four-demonstration model's peak probe speed in a sweep was
    6.1 mm/s, mostly cranial, against a reference of 4 mm/s lateral; 4.7 mm/s projected (4.4 with the isotropic
    default). For isotropic gains the two forms are equal."""
    ep0 = p[0] - p_d[0]
    ep1 = p[1] - p_d[1]
    ep2 = p[2] - p_d[2]
    ev0 = v[0] - v_d[0]
    ev1 = v[1] - v_d[1]
    ev2 = v[2] - v_d[2]
    fp0 = ep0
    fp1 = ep1
    fp2 = ep2
    fv0 = ev0
    fv1 = ev1
    fv2 = ev2
    if U.shape[1] < 3:  # P e = Σ_k u_k (u_kᵀ e); with three free directions P = I
        fp0 = fp1 = fp2 = fv0 = fv1 = fv2 = 0.0
    for k in range(U.shape[1] if U.shape[1] < 3 else 0):
        cp = U[0, k] * ep0 + U[1, k] * ep1 + U[2, k] * ep2
        cv = U[0, k] * ev0 + U[1, k] * ev1 + U[2, k] * ev2
        fp0 += U[0, k] * cp
        fp1 += U[1, k] * cp
        fp2 += U[2, k] * cp
        fv0 += U[0, k] * cv
        fv1 += U[1, k] * cv
        fv2 += U[2, k] * cv
    a0 = (
        a_d[0]
        - (K_P[0, 0] * fp0 + K_P[0, 1] * fp1 + K_P[0, 2] * fp2)
        - (K_D[0, 0] * fv0 + K_D[0, 1] * fv1 + K_D[0, 2] * fv2)
    )
    a1 = (
        a_d[1]
        - (K_P[1, 0] * fp0 + K_P[1, 1] * fp1 + K_P[1, 2] * fp2)
        - (K_D[1, 0] * fv0 + K_D[1, 1] * fv1 + K_D[1, 2] * fv2)
    )
    a2 = (
        a_d[2]
        - (K_P[2, 0] * fp0 + K_P[2, 1] * fp1 + K_P[2, 2] * fp2)
        - (K_D[2, 0] * fv0 + K_D[2, 1] * fv1 + K_D[2, 2] * fv2)
    )
    for k in range(U.shape[1]):
        out[k] = U[0, k] * a0 + U[1, k] * a1 + U[2, k] * a2


@numba.njit(cache=True)
def projected_rows(U: FloatArray, J: FloatArray, dJdq: FloatArray, S_out: FloatArray, d_out: FloatArray) -> None:
    """S = Uᵀ J[:3], d = Uᵀ J̇q̇[:3] (the linear rows of the tip Jacobian along the free directions)."""
    n = J.shape[1]
    for k in range(U.shape[1]):
        for j in range(n):
            S_out[k, j] = U[0, k] * J[0, j] + U[1, k] * J[1, j] + U[2, k] * J[2, j]
        d_out[k] = U[0, k] * dJdq[0] + U[1, k] * dJdq[1] + U[2, k] * dJdq[2]


@numba.njit(cache=True)
def orientation_pd(
    K_P: FloatArray,
    K_D: FloatArray,
    R: FloatArray,
    R_d: FloatArray,
    omega: FloatArray,
    omega_d: FloatArray,
    domega_d: FloatArray,
    out: FloatArray,
) -> None:
    """out = ω̇_d − K_D (ω − ω_d) + K_P R e_R, with R e_R = ½ (R_d Rᵀ − R R_dᵀ)^∨ (world axes, (8))."""
    # E = R_d Rᵀ; only its skew part is needed.
    e = [0.0, 0.0, 0.0]
    for a, b, idx in ((2, 1, 0), (0, 2, 1), (1, 0, 2)):
        s = 0.0
        for j in range(3):
            s += R_d[a, j] * R[b, j] - R_d[b, j] * R[a, j]
        e[idx] = 0.5 * s
    for i in range(3):
        acc = domega_d[i]
        for j in range(3):
            acc += K_P[i, j] * e[j] - K_D[i, j] * (omega[j] - omega_d[j])
        out[i] = acc


@numba.njit(cache=True)
def wrench_in_basis(R: FloatArray, wrench_world: FloatArray, B_c: FloatArray, out: FloatArray) -> None:
    """out = B_cᵀ [Rᵀ f; Rᵀ m]: the world wrench expressed in frame E and projected on the contact basis."""
    local = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    for i in range(3):
        f = 0.0
        m = 0.0
        for j in range(3):
            f += R[j, i] * wrench_world[j]
            m += R[j, i] * wrench_world[3 + j]
        local[i] = f
        local[3 + i] = m
    for k in range(B_c.shape[1]):
        s = 0.0
        for i in range(6):
            s += B_c[i, k] * local[i]
        out[k] = s


@numba.njit(cache=True)
def joint_pd(
    kp: float,
    kd: float,
    q: FloatArray,
    q_d: FloatArray,
    dq: FloatArray,
    dq_d: FloatArray,
    ddq_d: FloatArray,
    out: FloatArray,
) -> None:
    """out = q̈_d + K_D (q̇_d − q̇) − K_P (q − q_d), scalar gains (the posture task; K_P = 0 leaves q free)."""
    for i in range(out.shape[0]):
        acc = (dq_d[i] - dq[i]) * kd + ddq_d[i]
        if kp:
            acc -= kp * (q[i] - q_d[i])
        out[i] = acc


@numba.njit(cache=True)
def clamped_pi(
    kp: float,
    ki: float,
    integral_limit: float,
    measured: FloatArray,
    reference: FloatArray,
    dt: float,
    integral: FloatArray,
    out: FloatArray,
) -> None:
    """out = f_d − K_P e − K_I ∫e with e = f − f_d; the integral is clamped to ±``integral_limit`` (anti-windup).

    The clamp is Python's ``min(limit, max(-limit, x))`` written out, NaN included: a NaN reading leaves the
    integral at −limit, as in ``ContactForceTask.virtual_input``.
    """
    if reference.shape[0] < out.shape[0]:
        raise IndexError("the force reference has fewer entries than the contact has directions")
    for i in range(out.shape[0]):
        f_d = reference[i]
        error = measured[i] - f_d
        accumulated = integral[i] + error * dt
        if not accumulated > -integral_limit:
            accumulated = -integral_limit
        if not accumulated < integral_limit:
            accumulated = integral_limit
        integral[i] = accumulated
        out[i] = f_d - kp * error - ki * accumulated


@numba.njit(cache=True)
def tick_context(
    R: FloatArray, B_u_linear: FloatArray, J: FloatArray, dq: FloatArray, U_out: FloatArray, twist_out: FloatArray
) -> None:
    """U = R B_u (the free linear directions in world axes, (3, k)) and the tip twist J q̇ (world axes)."""
    for i in range(3):
        for c in range(U_out.shape[1]):
            U_out[i, c] = R[i, 0] * B_u_linear[0, c] + R[i, 1] * B_u_linear[1, c] + R[i, 2] * B_u_linear[2, c]
    for r in range(6):
        s = 0.0
        for j in range(dq.shape[0]):
            s += J[r, j] * dq[j]
        twist_out[r] = s
