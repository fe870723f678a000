"""``ForceMotionController``: one control tick from an observation and references to a torque command."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control.config import ControllerConfig
from controller.dynamics import ArmModel, DynamicsState
from controller.errors import QpError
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
        self.posture = PostureTask(c.posture_kp_per_s2, c.posture_kd_per_s, c.posture_weight)
        self.position = PositionTask(c.position_kp_per_s2, c.position_kd_per_s, c.position_weight)
        self.orientation = OrientationTask(c.orientation_kp_per_s2, c.orientation_kd_per_s, c.orientation_weight)
        self.force = ContactForceTask(c.force_kp, c.force_ki_per_s, c.force_weight)
        self.motion_tasks: tuple[MotionTask, ...] = (self.posture, self.position, self.orientation)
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
        self._v_force = np.zeros(contact.n_c)
        self.builder.set_weights(
            np.concatenate([np.full(d, t.weight) for d, t in zip(dims, self.motion_tasks, strict=True)]),
            np.full(contact.n_c, self.force.weight),
        )
        self._friction_per_n = np.zeros(3)
        self._ctx = self._ctx_placeholder(contact)
        self._ctx.U_world = np.zeros((3, contact.n_u_linear))
        self._ctx.B_c = self.builder.B_c
        # Contiguous copies for the compiled outer loop (one specialisation for every contact model).
        self._B_u_linear = np.ascontiguousarray(contact.B_u_linear, dtype=float)
        self._B_c_probe_normal = contact.B_c[:3, 0].copy() if contact.n_c else np.zeros(3)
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
        problem = self.builder.build(dyn, self._v_motion, self._v_force, self._friction_per_n)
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
        np.dot(obs.T_world_probe[:3, :3], self.contact.B_u_linear, out=ctx.U_world)
        if self.contact.n_c:
            self.builder.set_normal(obs.T_world_probe[:3, :3], ref.contact_normal_world)
        np.dot(ctx.dyn.J_world, obs.dq_rad_s, out=ctx.twist_world)
        for task, v, S, d, per_tick in self._bound:
            task.virtual_input(ctx, v)
            if per_tick:
                task.jacobian(ctx, S, d)
        if self.contact.n_c:
            self.force.virtual_input(ctx, self._v_force)
            self._friction_model(ctx)

    def _outer_loop_compiled(self, ctx: TickContext) -> None:
        """(7) in one compiled call, with the tasks' current gains; writes the same buffers and task state.

        Scalars are passed as floats so that an integer gain set at runtime cannot trigger a new compilation.
        """
        obs, ref, dyn, b = ctx.obs, ctx.ref, ctx.dyn, self.builder
        posture, position, orientation, force = self.posture, self.position, self.orientation, self.force
        if force.integral_ns.shape[0] != self.contact.n_c:
            force.resize(self.contact.n_c)
        outer_loop(
            obs.q_rad,
            obs.dq_rad_s,
            obs.T_world_probe,
            obs.wrench_world,
            float(ctx.dt_s),
            ref.q_rad,
            ref.dq_rad_s,
            ref.ddq_rad_s2,
            ref.p_m,
            ref.dp_m_s,
            ref.ddp_m_s2,
            ref.R,
            ref.omega_rad_s,
            ref.domega_rad_s2,
            ref.force_n,
            ref.sliding_dir_world,
            ref.contact_normal_world,
            dyn.J_world,
            dyn.dJdq_world,
            float(posture.kp_per_s2),
            float(posture.kd_per_s),
            position.K_P,
            position.K_D,
            orientation.K_P,
            orientation.K_D,
            float(force.kp),
            float(force.ki_per_s),
            float(force.integral_limit_n),
            self._B_u_linear,
            self._B_c_probe_normal,
            float(self.contact.friction_mu),
            ctx.U_world,
            ctx.twist_world,
            b.B_c,
            self._v_motion,
            b.S,
            b.d,
            self._v_force,
            force.measured,
            force.integral_ns,
            self._friction_per_n,
        )

    def _friction_model(self, ctx: TickContext) -> None:
        """f_u of (4a) per newton of normal force: −μ ŝ, ŝ the known sliding direction in the face plane (frame E)."""
        friction_per_newton(
            ctx.obs.T_world_probe[:3, :3], ctx.ref.sliding_dir_world, self.contact.friction_mu, self._friction_per_n
        )
