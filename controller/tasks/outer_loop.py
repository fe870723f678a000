"""The outer loop (7) of one tick in one compiled call: the tick's geometry, every task's block of v*, the motion
tasks' rows (S, d) and the friction model the QP folds into its wrench map.

The task classes state the loop block by block, and ``ForceMotionController(compiled=False)`` runs them. Per tick
they are about fifteen numpy and kernel calls, each paying interpreter and numba-dispatch overhead (~15 µs of a
50 µs budget, for ~300 multiply-adds). ``outer_loop`` composes the same per-task kernels of
``controller.tasks.kernels`` inside one compiled call; tests/controller/tasks/test_outer_loop.py holds it to the
task classes at 1e-12. The stacked layout is the controller's: rows [posture (n) | position (k) | orientation (3)].

numba's on-disk cache keys on this file alone, while the kernels it inlines live in ``controller.tasks.kernels`` and
``controller.qp.assemble``: after editing one of those, touch this file (or delete its ``__pycache__/outer_loop.*``
entries), or the previously compiled loop keeps running. test_outer_loop.py fails on such a stale loop.
"""

from __future__ import annotations

import numba

from controller.qp.assemble import friction_per_newton
from controller.tasks.kernels import (
    clamped_pi,
    joint_pd,
    orientation_pd,
    projected_pd,
    projected_rows,
    wrench_in_basis,
)
from controller.types import FloatArray


@numba.njit(cache=True)
def outer_loop(
    # This tick's observation.
    q: FloatArray,
    dq: FloatArray,
    T_world_tip: FloatArray,
    wrench_world: FloatArray,
    dt_s: float,
    # References (``References``'s fields, in its order).
    q_d: FloatArray,
    dq_d: FloatArray,
    ddq_d: FloatArray,
    p_d: FloatArray,
    dp_d: FloatArray,
    ddp_d: FloatArray,
    R_d: FloatArray,
    omega_d: FloatArray,
    domega_d: FloatArray,
    f_d: FloatArray,
    sliding_dir_world: FloatArray,
    normal_world: FloatArray,
    # Model terms.
    J_world: FloatArray,
    dJdq_world: FloatArray,
    # Gains: posture (scalars), position and orientation (3, 3), force PI.
    posture_kp: float,
    posture_kd: float,
    K_P: FloatArray,
    K_D: FloatArray,
    K_R_P: FloatArray,
    K_R_D: FloatArray,
    force_kp: float,
    force_ki: float,
    force_integral_limit_n: float,
    # Contact model: free linear directions and the probe-axis normal column of B_c (frame E), μ.
    B_u_linear: FloatArray,
    B_c_probe_normal: FloatArray,
    friction_mu: float,
    # Outputs: the context, the stacked motion blocks, the force block and its state, the friction model.
    U_world: FloatArray,
    twist_world: FloatArray,
    B_c: FloatArray,
    v_motion: FloatArray,
    S: FloatArray,
    d: FloatArray,
    v_force: FloatArray,
    force_measured: FloatArray,
    force_integral: FloatArray,
    friction_per_n: FloatArray,
) -> None:
    n = q.shape[0]
    k = U_world.shape[1]
    n_c = B_c.shape[1]
    R = T_world_tip[:3, :3]
    # The tick's context: U = R B_u (free directions, world axes) and the tip twist J q̇.
    for i in range(3):
        for c in range(k):
            U_world[i, c] = R[i, 0] * B_u_linear[0, c] + R[i, 1] * B_u_linear[1, c] + R[i, 2] * B_u_linear[2, c]
    for r in range(6):
        s = 0.0
        for j in range(n):
            s += J_world[r, j] * dq[j]
        twist_world[r] = s
    # (7), motion blocks: posture (S = I, d = 0, written once), unconstrained position, orientation with (8).
    joint_pd(posture_kp, posture_kd, q, q_d, dq, dq_d, ddq_d, v_motion[:n])
    position = slice(n, n + k)
    projected_pd(K_P, K_D, T_world_tip[:3, 3], p_d, twist_world, dp_d, ddp_d, U_world, v_motion[position])
    projected_rows(U_world, J_world, dJdq_world, S[position], d[position])
    orientation = slice(n + k, n + k + 3)
    orientation_pd(K_R_P, K_R_D, R, R_d, twist_world[3:], omega_d, domega_d, v_motion[orientation])
    S[orientation] = J_world[3:]
    d[orientation] = dJdq_world[3:]
    if n_c == 0:
        return
    # The contact: the normal column of B_c along the surface normal (Rᵀ n) when one is known, as
    # ``InverseDynamicsQp.set_normal``; then the force block, PI on the F/T reading; then f_u of (4a) per newton.
    if normal_world[0] == 0.0 and normal_world[1] == 0.0 and normal_world[2] == 0.0:
        B_c[:3, 0] = B_c_probe_normal
    else:
        for j in range(3):
            B_c[j, 0] = normal_world[0] * R[0, j] + normal_world[1] * R[1, j] + normal_world[2] * R[2, j]
    wrench_in_basis(R, wrench_world, B_c, force_measured)
    limit = force_integral_limit_n / force_ki if force_ki > 0 else float("inf")
    clamped_pi(force_kp, force_ki, limit, force_measured, f_d, dt_s, force_integral, v_force)
    friction_per_newton(R, sliding_dir_world, friction_mu, friction_per_n)
