"""``ForceMotionController``: one control tick from an observation and references to a torque command."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control.config import ControllerConfig
from controller.dynamics import ArmModel, DynamicsState
from controller.errors import QpError
from controller.qp.builder import InverseDynamicsQp
from controller.qp.contact import ContactModel
from controller.qp.solution import QpSolution
from controller.qp.solvers import QpSolver, make_solver
from controller.robots.base import Action, FloatArray, Observation
from controller.tasks import (
    ContactForceTask,
    MotionTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    References,
    TickContext,
)


@dataclass(frozen=True)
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
    ) -> None:
        self.model = model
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
        self._slices = []
        start = 0
        for dim in dims:
            self._slices.append(slice(start, start + dim))
            start += dim
        self._S = np.zeros((m, n))
        self._d = np.zeros(m)
        self._v_motion = np.zeros(m)
        self._w_motion = np.concatenate([np.full(d, t.weight) for d, t in zip(dims, self.motion_tasks, strict=True)])
        self._v_force = np.zeros(contact.n_c)
        self._w_force = np.full(contact.n_c, self.force.weight)
        self._friction_per_n = np.zeros(3)
        self.builder = InverseDynamicsQp(n, contact, m, self.model.tau_limit_nm, self.config.force_max_n)
        for task in (*self.motion_tasks, self.force):
            task.reset()
        self.solver.reset()

    def step(self, obs: Observation, ref: References, dt_s: float) -> ControlOutput:
        """Outer loop (7) then inner loop (13). Raises ``QpError`` when the QP gives no trustworthy command."""
        dyn = self.model.update(obs.q_rad, obs.dq_rad_s)
        ctx = TickContext(obs, dyn, ref, self.contact, obs.R_world_probe @ self.contact.B_u_linear, dt_s)
        for task, rows in zip(self.motion_tasks, self._slices, strict=True):
            task.virtual_input(ctx, self._v_motion[rows])
            task.jacobian(ctx, self._S[rows], self._d[rows])
        if self.contact.n_c:
            self.force.virtual_input(ctx, self._v_force)
            self._friction_model(ctx)
        problem = self.builder.build(
            dyn, self._S, self._d, self._v_motion, self._w_motion, self._v_force, self._w_force, self._friction_per_n
        )
        solution = self.solver.solve(problem)
        if not solution.status.ok:
            raise QpError(
                f"inner-loop QP failed with status {solution.status.value} ({solution.solver})", solution.status
            )
        u = solution.u
        n = self.model.n
        action = Action(tau_nm=u[:n].copy(), ddq_rad_s2=self.builder.joint_acceleration(u))
        return ControlOutput(action, solution, u[n:].copy(), self.force.measured.copy())

    def _friction_model(self, ctx: TickContext) -> None:
        """f_u of (4a) per newton of normal force: −μ ŝ, ŝ the known sliding direction in the face plane (frame E)."""
        mu = self.contact.friction_mu
        if mu == 0.0 or not ctx.ref.sliding_dir_world.any():
            self._friction_per_n[:] = 0.0
            return
        slide_tip = ctx.obs.R_world_probe.T @ ctx.ref.sliding_dir_world
        slide_tip[2] = 0.0  # friction lies in the face's plane
        norm = np.linalg.norm(slide_tip)
        np.multiply(slide_tip, -mu / norm if norm > 0 else 0.0, out=self._friction_per_n)
