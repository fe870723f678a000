"""``ForceMotionController``: one control tick from an observation and references to a torque command.

The motion tasks are planned under the normal force the F/T sensor measures (``controller.qp.builder``): when the
skin pushes harder or softer than commanded (a patient who moves), the difference moves the probe along the normal,
which is the force loop's business, instead of sideways and tipping it through the arm's operational-space inertia.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control.config import ControllerConfig
from controller.dynamics import ArmModel, DynamicsState
from controller.errors import ConfigError, QpError
from controller.qp.assemble import friction_per_newton
from controller.qp.builder import InverseDynamicsQp
from controller.qp.contact import ContactModel
from controller.qp.solution import QpSolution
from controller.qp.solvers import QpSolver, make_solver
from controller.robots.base import Action, Observation
from controller.tasks import (
    ContactForceTask,
    MotionTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    References,
    TickContext,
)
from controller.tasks.kernels import tick_context
from controller.tasks.layout import CONTACT, CONTEXT, GAINS, N_JOINTS
from controller.tasks.outer_loop import outer_loop
from controller.types import FloatArray


@dataclass(frozen=True, slots=True)
class ControlOutput:
    action: Action
    solution: QpSolution
    force_command: FloatArray  # (n_c,) f_c chosen by the QP, contact basis
    force_measured: FloatArray  # (n_c,) f_c from the F/T sensor, contact basis


class ForceMotionController:
    def __init__(
        self,
        model: ArmModel,
        contact: ContactModel,
        config: ControllerConfig | None = None,
        solver: QpSolver | None = None,
        compiled: bool = True,
    ) -> None:
        """``compiled`` runs the outer loop (7) in one compiled call (``controller.tasks.outer_loop``); False runs
        it task by task through the task classes. Both read the tasks' gains and update their state each tick."""
        self.model = model
        self.compiled = compiled
        self.config = c = config or ControllerConfig()
        self.solver = solver or make_solver(c.solver)
        if model.n != N_JOINTS:
            raise ConfigError(f"the arm model has {model.n} joints; the outer loop's references hold {N_JOINTS}")
        # One flat buffer for every task's gains (``GAINS``); each task reads and writes its block through a view.
        self.gains = np.zeros(GAINS.size)
        self.posture = PostureTask(
            c.posture_kp_per_s2, c.posture_kd_per_s, c.posture_weight, gains=GAINS.posture.of(self.gains)
        )
        self.position = PositionTask(
            c.position_kp_per_s2, c.position_kd_per_s, c.position_weight, gains=GAINS.position.of(self.gains)
        )
        self.orientation = OrientationTask(
            c.orientation_kp_per_s2,
            c.orientation_kd_per_s,
            c.orientation_weight,
            gains=GAINS.orientation.of(self.gains),
        )
        self.force = ContactForceTask(c.force_kp, c.force_ki_per_s, c.force_weight, gains=GAINS.force.of(self.gains))
        self.motion_tasks: tuple[MotionTask, ...] = (self.posture, self.position, self.orientation)
        # Plan the motion tasks under the measured normal force (``controller.qp.builder``); the scan turns it off
        # when the safety layer stops on a sensor rule (the reading is then what failed).
        self.plan_under_measured_force = c.motion_under_measured_force
        self.set_contact(contact)

    @property
    def dynamics(self) -> DynamicsState:
        return self.model.state

    def set_contact(self, contact: ContactModel) -> None:
        """Switch the contact model (free, normal, face); resizes the QP and clears integrators and warm start."""
        self.contact = contact
        n = self.model.n
        dims = [task.dim(contact) for task in self.motion_tasks]
        m = sum(dims)
        self.builder = InverseDynamicsQp(n, contact, m, self.model.tau_limit_nm, self.config.force_max_n)
        self._v_motion = np.zeros(m)
        self.builder.set_weights(
            np.concatenate([np.full(d, t.weight) for d, t in zip(dims, self.motion_tasks, strict=True)]),
            np.full(contact.n_c, self.force.weight),
        )
        k = contact.n_u_linear
        # The contact's constants and the tick's context, flat for the compiled loop (``CONTACT``, ``CONTEXT``).
        self._contact_terms = np.zeros(CONTACT.size(k))
        self._contact_terms[CONTACT.friction_mu.offset] = contact.friction_mu
        if contact.n_c:
            CONTACT.probe_normal.of(self._contact_terms)[:] = contact.B_c[:3, 0]
        self._contact_terms[CONTACT.B_u_linear_offset :] = np.asarray(contact.B_u_linear, dtype=float).reshape(-1)
        self._B_u_linear = self._contact_terms[CONTACT.B_u_linear_offset :].reshape(3, k)
        self._context = np.zeros(CONTEXT.size(k))
        self._friction_per_n = CONTEXT.friction_per_n.of(self._context)
        self._ctx = self._ctx_placeholder(contact)
        self._ctx.U_world = self._context[CONTEXT.U_world_offset :].reshape(3, k)
        self._ctx.twist_world = CONTEXT.twist_world.of(self._context)
        self._ctx.B_c = self.builder.B_c
        # Views of the stacked buffers, one (task, v*, S, d, S-changes-per-tick) per motion task.
        self._bound: list[tuple[MotionTask, FloatArray, FloatArray, FloatArray, bool]] = []
        start = 0
        for task, dim in zip(self.motion_tasks, dims, strict=True):
            rows = slice(start, start + dim)
            start += dim
            S, d = self.builder.S[rows], self.builder.d[rows]
            if task.jacobian_is_constant:
                task.jacobian(self._ctx, S, d)
            self._bound.append((task, self._v_motion[rows], S, d, not task.jacobian_is_constant))
        for each in (*self.motion_tasks, self.force):
            each.reset()
        self.force.resize(contact.n_c)
        self.solver.reset()

    def _ctx_placeholder(self, contact: ContactModel) -> TickContext:
        n = self.model.n
        empty = Observation(0.0, np.zeros(n), np.zeros(n), np.eye(4), np.zeros(6))
        return TickContext(empty, self.model.state, References(), contact, 1e-3)

    def step(self, obs: Observation, ref: References, dt_s: float) -> ControlOutput:
        """Outer loop (7) then inner loop (13). Raises ``QpError`` when the QP gives no trustworthy command."""
        dyn = self.model.update(obs.q_rad, obs.dq_rad_s)
        ctx = self._ctx
        ctx.obs, ctx.dyn, ctx.ref, ctx.dt_s = obs, dyn, ref, dt_s
        if self.compiled:
            self._outer_loop_compiled(ctx)
        else:
            self._outer_loop_tasks(ctx)
        measured_n, axis_moment_nm = None, 0.0
        if self.plan_under_measured_force and self.contact.n_c:
            measured_n = float(self.force.measured[0])
            # the skin's torsion about the probe axis z_E: z_Eᵀ m (world axes)
            axis_moment_nm = float(obs.T_world_probe[:3, 2] @ obs.wrench_world[3:])
        problem = self.builder.build(
            dyn, self._v_motion, self.force.command, self._friction_per_n, measured_n, axis_moment_nm
        )
        solution = self.solver.solve(problem)
        if not solution.status.ok:
            raise QpError(
                f"inner-loop QP failed with status {solution.status.value} ({solution.solver})", solution.status
            )
        u, n = solution.u, self.model.n
        action = Action(tau_nm=u[:n], ddq_rad_s2=self.builder.joint_acceleration(u))
        return ControlOutput(action, solution, u[n:], self.force.measured.copy())

    def _outer_loop_tasks(self, ctx: TickContext) -> None:
        """(7) task by task: the context, each motion task's v* and rows, the force task and the friction model."""
        obs, ref = ctx.obs, ctx.ref
        tick_context(
            obs.T_world_probe[:3, :3], self._B_u_linear, ctx.dyn.J_world, obs.dq_rad_s, ctx.U_world, ctx.twist_world
        )
        if self.contact.n_c:
            self.builder.set_normal(obs.T_world_probe[:3, :3], ref.contact_normal_world)
        for task, v, S, d, per_tick in self._bound:
            task.virtual_input(ctx, v)
            if per_tick:
                task.jacobian(ctx, S, d)
        if self.contact.n_c:
            self._resize_force_state()
            self.force.virtual_input(ctx, self.force.command)
            self._friction_model(ctx)

    def _resize_force_state(self) -> None:
        if self.force.integral_ns.shape[0] != self.contact.n_c:  # a reset() between ticks left it empty
            self.force.resize(self.contact.n_c)

    def _outer_loop_compiled(self, ctx: TickContext) -> None:
        """(7) in one compiled call on the flat buffers the tasks and the references are views of.

        The gains live in a float64 buffer, so an integer gain set at runtime is stored as a float and cannot make
        numba compile a second specialisation; dt is passed as a float for the same reason.
        """
        obs, dyn, b = ctx.obs, ctx.dyn, self.builder
        self._resize_force_state()
        outer_loop(
            obs.q_rad,
            obs.dq_rad_s,
            obs.T_world_probe,
            obs.wrench_world,
            dyn.J_world,
            dyn.dJdq_world,
            float(ctx.dt_s),
            ctx.ref.buffer,
            self.gains,
            self._contact_terms,
            self._context,
            self._v_motion,
            b.S,
            b.d,
            b.B_c,
            self.force.state,
        )

    def _friction_model(self, ctx: TickContext) -> None:
        """f_u of (4a) per newton of normal force: −μ ŝ, ŝ the known sliding direction in the face plane (frame E)."""
        friction_per_newton(
            ctx.obs.T_world_probe[:3, :3], ctx.ref.sliding_dir_world, self.contact.friction_mu, self._friction_per_n
        )
