"""The outer loop (7) of one tick in one compiled call: the tick's geometry, every task's block of v*, the motion
tasks' rows (S, d) and the friction model the QP folds into its wrench map.

The task classes state the loop block by block, and ``ForceMotionController(compiled=False)`` runs them. Per tick
they are about fifteen numpy and kernel calls, each paying interpreter and numba-dispatch overhead (~15 µs of a
50 µs budget, for ~300 multiply-adds). ``outer_loop`` composes the same per-task kernels of
``controller.tasks.kernels`` inside one compiled call; tests/controller/tasks/test_outer_loop.py holds it to the
task classes at 1e-12. The stacked layout is the controller's: rows [posture (n) | position (k) | orientation (3)].

It takes a handful of arrays: numba unboxes each argument on every call (~0.14 µs an array), so the references, the
gains, the contact's constants and the tick's context come as one flat buffer each, laid out by
``controller.tasks.layout`` (the task classes and ``References`` read the same memory through views).

numba's on-disk cache keys on this file alone, while the kernels it inlines live in ``controller.tasks.kernels`` and
``controller.qp.assemble`` and its offsets in ``controller.tasks.layout``: after editing one of those, touch this
file (or delete its ``__pycache__/outer_loop.*`` entries), or the previously compiled loop keeps running.
test_outer_loop.py fails on such a stale loop.
"""

from __future__ import annotations

import numba

from controller.qp.assemble import friction_per_newton
from controller.tasks.force import COMMAND, INTEGRAL, MEASURED
from controller.tasks.kernels import (
    clamped_pi,
    joint_pd,
    orientation_pd,
    projected_pd,
    projected_rows,
    tick_context,
    wrench_in_basis,
)
from controller.tasks.layout import CONTACT, CONTEXT, GAINS, N_JOINTS, REFERENCES
from controller.types import FloatArray

# Offsets as plain ints: numba freezes them into the compiled loop.
_Q, _DQ, _DDQ = REFERENCES.q_rad.offset, REFERENCES.dq_rad_s.offset, REFERENCES.ddq_rad_s2.offset
_P, _DP, _DDP = REFERENCES.p_m.offset, REFERENCES.dp_m_s.offset, REFERENCES.ddp_m_s2.offset
_R, _W, _DW = REFERENCES.R.offset, REFERENCES.omega_rad_s.offset, REFERENCES.domega_rad_s2.offset
_SLIDE, _NORMAL = REFERENCES.sliding_dir_world.offset, REFERENCES.contact_normal_world.offset
_F, _F_COUNT = REFERENCES.force_n.offset, REFERENCES.force_count.offset
_POSTURE, _POSITION, _ORIENTATION, _FORCE = (
    GAINS.posture.offset,
    GAINS.position.offset,
    GAINS.orientation.offset,
    GAINS.force.offset,
)
_MU, _PROBE_NORMAL, _B_U = CONTACT.friction_mu.offset, CONTACT.probe_normal.offset, CONTACT.B_u_linear_offset
_TWIST, _FRICTION, _U = CONTEXT.twist_world.offset, CONTEXT.friction_per_n.offset, CONTEXT.U_world_offset


@numba.njit(cache=True)
def outer_loop(
    # This tick's observation and model terms.
    q: FloatArray,
    dq: FloatArray,
    T_world_tip: FloatArray,
    wrench_world: FloatArray,
    J_world: FloatArray,
    dJdq_world: FloatArray,
    dt_s: float,
    # Flat buffers (``controller.tasks.layout``): References.buffer, the controller's gains, the contact's constants.
    references: FloatArray,
    gains: FloatArray,
    contact: FloatArray,
    # Outputs: the tick's context (flat), the stacked motion blocks and rows, B_c, the force task's state (3, n_c).
    context: FloatArray,
    v_motion: FloatArray,
    S: FloatArray,
    d: FloatArray,
    B_c: FloatArray,
    force_state: FloatArray,
) -> None:
    n = q.shape[0]
    if n != N_JOINTS:
        raise IndexError("the references hold posture blocks for N_JOINTS joints only")
    k = (contact.shape[0] - _B_U) // 3
    n_c = B_c.shape[1]
    R = T_world_tip[:3, :3]
    twist_world = context[_TWIST : _TWIST + 6]
    U_world = context[_U : _U + 3 * k].reshape((3, k))
    # The tick's context: U = R B_u (free directions, world axes) and the tip twist J q̇.
    tick_context(R, contact[_B_U : _B_U + 3 * k].reshape((3, k)), J_world, dq, U_world, twist_world)
    # (7), motion blocks: posture (S = I, d = 0, written once), unconstrained position, orientation with (8).
    joint_pd(
        gains[_POSTURE],
        gains[_POSTURE + 1],
        q,
        references[_Q : _Q + n],
        dq,
        references[_DQ : _DQ + n],
        references[_DDQ : _DDQ + n],
        v_motion[:n],
    )
    position = slice(n, n + k)
    projected_pd(
        gains[_POSITION : _POSITION + 9].reshape((3, 3)),
        gains[_POSITION + 9 : _POSITION + 18].reshape((3, 3)),
        T_world_tip[:3, 3],
        references[_P : _P + 3],
        twist_world,
        references[_DP : _DP + 3],
        references[_DDP : _DDP + 3],
        U_world,
        v_motion[position],
    )
    projected_rows(U_world, J_world, dJdq_world, S[position], d[position])
    orientation = slice(n + k, n + k + 3)
    orientation_pd(
        gains[_ORIENTATION : _ORIENTATION + 9].reshape((3, 3)),
        gains[_ORIENTATION + 9 : _ORIENTATION + 18].reshape((3, 3)),
        R,
        references[_R : _R + 9].reshape((3, 3)),
        twist_world[3:],
        references[_W : _W + 3],
        references[_DW : _DW + 3],
        v_motion[orientation],
    )
    S[orientation] = J_world[3:]
    d[orientation] = dJdq_world[3:]
    if n_c == 0:
        return
    # The contact: the normal column of B_c along the surface normal (Rᵀ n) when one is known, as
    # ``InverseDynamicsQp.set_normal``; then the force block, PI on the F/T reading; then f_u of (4a) per newton.
    normal = references[_NORMAL : _NORMAL + 3]
    if normal[0] == 0.0 and normal[1] == 0.0 and normal[2] == 0.0:
        B_c[:3, 0] = contact[_PROBE_NORMAL : _PROBE_NORMAL + 3]
    else:
        for j in range(3):
            B_c[j, 0] = normal[0] * R[0, j] + normal[1] * R[1, j] + normal[2] * R[2, j]
    measured = force_state[MEASURED]
    wrench_in_basis(R, wrench_world, B_c, measured)
    kp, ki, integral_limit_n = gains[_FORCE], gains[_FORCE + 1], gains[_FORCE + 2]
    limit = integral_limit_n / ki if ki > 0 else float("inf")
    f_d = references[_F : _F + int(references[_F_COUNT])]
    clamped_pi(kp, ki, limit, measured, f_d, dt_s, force_state[INTEGRAL], force_state[COMMAND])
    friction_per_newton(R, references[_SLIDE : _SLIDE + 3], contact[_MU], context[_FRICTION : _FRICTION + 3])
