"""``outer_loop`` (one compiled call) against the task classes it fuses, block by block, at 1e-12."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from controller.dynamics import ArmModel, DynamicsState
from controller.qp import ContactModel
from controller.qp.assemble import friction_per_newton
from controller.qp.builder import InverseDynamicsQp
from controller.robots.base import Observation
from controller.tasks import ContactForceTask, OrientationTask, PositionTask, PostureTask, References, TickContext
from controller.tasks.force import COMMAND, INTEGRAL, MEASURED
from controller.tasks.layout import CONTACT, CONTEXT, GAINS
from controller.tasks.outer_loop import outer_loop
from tests.controller.conftest import random_configuration

ATOL = 1e-12
CONTACTS = {
    "free": ContactModel.free(),
    "normal": ContactModel.normal(friction_mu=0.3),
    "face": ContactModel.face(friction_mu=0.5),
}


@dataclass
class Tasks:
    posture: PostureTask
    position: PositionTask
    orientation: OrientationTask
    force: ContactForceTask


@dataclass
class Compiled:
    """The kernel's outputs and the force task's state, sized for one contact model: flat buffers and their views."""

    context: np.ndarray
    force_state: np.ndarray
    B_c: np.ndarray
    v_motion: np.ndarray
    S: np.ndarray
    d: np.ndarray

    @classmethod
    def allocate(cls, contact: ContactModel, n: int) -> Compiled:
        m, n_c, k = n + contact.n_u_linear + 3, contact.n_c, contact.n_u_linear
        return cls(
            np.zeros(CONTEXT.size(k)),
            np.zeros((3, n_c)),
            np.ascontiguousarray(contact.B_c, dtype=float).copy(),
            np.zeros(m),
            np.zeros((m, n)),
            np.zeros(m),
        )

    @property
    def U_world(self) -> np.ndarray:
        return self.context[CONTEXT.U_world_offset :].reshape(3, -1)

    @property
    def twist_world(self) -> np.ndarray:
        return CONTEXT.twist_world.of(self.context)

    @property
    def friction_per_n(self) -> np.ndarray:
        return CONTEXT.friction_per_n.of(self.context)

    @property
    def v_force(self) -> np.ndarray:
        return self.force_state[COMMAND]

    @property
    def measured(self) -> np.ndarray:
        return self.force_state[MEASURED]

    @property
    def integral(self) -> np.ndarray:
        return self.force_state[INTEGRAL]


def _gains(tasks: Tasks) -> np.ndarray:
    """The tasks' gains gathered into the controller's layout (the controller's tasks are views of such a buffer)."""
    gains = np.zeros(GAINS.size)
    GAINS.posture.of(gains)[:] = tasks.posture.kp_per_s2, tasks.posture.kd_per_s
    GAINS.position.of(gains)[:] = tasks.position.K_P, tasks.position.K_D
    GAINS.orientation.of(gains)[:] = tasks.orientation.K_P, tasks.orientation.K_D
    GAINS.force.of(gains)[:] = tasks.force.kp, tasks.force.ki_per_s, tasks.force.integral_limit_n
    return gains


def _contact_terms(contact: ContactModel) -> np.ndarray:
    terms = np.zeros(CONTACT.size(contact.n_u_linear))
    terms[CONTACT.friction_mu.offset] = contact.friction_mu
    if contact.n_c:
        CONTACT.probe_normal.of(terms)[:] = contact.B_c[:3, 0]
    terms[CONTACT.B_u_linear_offset :] = contact.B_u_linear.reshape(-1)
    return terms


def _random_tasks(rng: np.random.Generator, integral_limit_n: float) -> Tasks:
    return Tasks(
        PostureTask(float(rng.choice([0.0, rng.uniform(1.0, 50.0)])), rng.uniform(0.5, 5.0), 1e-3),
        PositionTask(rng.normal(400.0, 50.0, size=(3, 3)), rng.normal(40.0, 5.0, size=(3, 3)), 1.0),
        OrientationTask(rng.normal(400.0, 50.0, size=(3, 3)), rng.normal(40.0, 5.0, size=(3, 3)), 1.0),
        ContactForceTask(rng.uniform(0.5, 2.0), rng.uniform(10.0, 100.0), 1.0, integral_limit_n),
    )


def _random_tick(
    model: ArmModel, rng: np.random.Generator, contact: ContactModel, known_normal: bool
) -> tuple[Observation, DynamicsState, References]:
    q, dq = random_configuration(model, rng), rng.normal(scale=0.5, size=6)
    dyn = model.update(q, dq)
    wrench = np.r_[rng.normal(scale=10.0, size=3), rng.normal(scale=0.3, size=3)]
    obs = Observation(0.0, q, dq, model.tip_pose(q), wrench)
    normal = rng.normal(size=3) if known_normal else np.zeros(3)
    ref = References(
        q_rad=rng.normal(size=6),
        dq_rad_s=rng.normal(size=6),
        ddq_rad_s2=rng.normal(size=6),
        p_m=rng.normal(size=3),
        dp_m_s=rng.normal(size=3),
        ddp_m_s2=rng.normal(size=3),
        R=pin.exp3(rng.normal(size=3)),
        omega_rad_s=rng.normal(size=3),
        domega_rad_s2=rng.normal(size=3),
        force_n=rng.uniform(5.0, 15.0, size=contact.n_c),
        sliding_dir_world=rng.normal(size=3),
        contact_normal_world=normal / np.linalg.norm(normal) if known_normal else normal,
    )
    return obs, dyn, ref


def _run_compiled(
    tasks: Tasks, contact: ContactModel, obs: Observation, dyn: DynamicsState, ref: References, out: Compiled
) -> None:
    outer_loop(
        obs.q_rad,
        obs.dq_rad_s,
        obs.T_world_probe,
        obs.wrench_world,
        dyn.J_world,
        dyn.dJdq_world,
        1e-3,
        ref.buffer,
        _gains(tasks),
        _contact_terms(contact),
        out.context,
        out.v_motion,
        out.S,
        out.d,
        out.B_c,
        out.force_state,
    )


def _check_against_tasks(
    tasks: Tasks, builder: InverseDynamicsQp, obs: Observation, dyn: DynamicsState, ref: References, out: Compiled
) -> None:
    """Run the task classes on the same tick (advancing their force integral) and compare every output."""
    contact, R = builder.contact, obs.T_world_probe[:3, :3]
    n, k = obs.q_rad.shape[0], contact.n_u_linear
    ctx = TickContext(obs, dyn, ref, contact, 1e-3)
    ctx.U_world = R @ contact.B_u_linear
    ctx.twist_world = dyn.J_world @ obs.dq_rad_s
    builder.set_normal(R, ref.contact_normal_world)
    ctx.B_c = builder.B_c
    np.testing.assert_allclose(out.U_world, ctx.U_world, rtol=0, atol=ATOL)
    np.testing.assert_allclose(out.twist_world, ctx.twist_world, rtol=0, atol=ATOL)
    rows = {"posture": slice(0, n), "position": slice(n, n + k), "orientation": slice(n + k, n + k + 3)}
    for task in (tasks.posture, tasks.position, tasks.orientation):
        v, S, d = np.zeros(task.dim(contact)), np.zeros((task.dim(contact), n)), np.zeros(task.dim(contact))
        task.virtual_input(ctx, v)
        np.testing.assert_allclose(out.v_motion[rows[task.name]], v, rtol=0, atol=ATOL, err_msg=task.name)
        if task.jacobian_is_constant:
            continue  # the controller writes the posture rows once per contact mode; the kernel leaves them
        task.jacobian(ctx, S, d)
        np.testing.assert_allclose(out.S[rows[task.name]], S, rtol=0, atol=ATOL, err_msg=task.name)
        np.testing.assert_allclose(out.d[rows[task.name]], d, rtol=0, atol=ATOL, err_msg=task.name)
    np.testing.assert_array_equal(out.S[:n], 0.0)
    if not contact.n_c:
        return
    np.testing.assert_allclose(out.B_c, builder.B_c, rtol=0, atol=ATOL)
    v_force = np.zeros(contact.n_c)
    tasks.force.virtual_input(ctx, v_force)
    np.testing.assert_allclose(out.v_force, v_force, rtol=0, atol=ATOL)
    np.testing.assert_allclose(out.measured, tasks.force.measured, rtol=0, atol=ATOL)
    np.testing.assert_allclose(out.integral, tasks.force.integral_ns, rtol=0, atol=ATOL)
    friction = np.zeros(3)
    friction_per_newton(R, ref.sliding_dir_world, contact.friction_mu, friction)
    np.testing.assert_allclose(out.friction_per_n, friction, rtol=0, atol=ATOL)


@pytest.mark.parametrize("known_normal", [False, True], ids=["probe-axis", "known-normal"])
@pytest.mark.parametrize("contact_name", list(CONTACTS))
def test_outer_loop_matches_the_task_classes(
    arm_model: ArmModel, rng: np.random.Generator, contact_name: str, known_normal: bool
) -> None:
    contact = CONTACTS[contact_name]
    n = arm_model.n
    for _ in range(5):
        # A small anti-windup limit so that the integral reaches the clamp within the run.
        tasks = _random_tasks(rng, integral_limit_n=0.05)
        builder = InverseDynamicsQp(n, contact, n + contact.n_u_linear + 3, arm_model.tau_limit_nm, 25.0)
        out = Compiled.allocate(contact, n)
        tasks.force.resize(contact.n_c)
        clamped = 0
        for _ in range(20):
            obs, dyn, ref = _random_tick(arm_model, rng, contact, known_normal)
            _run_compiled(tasks, contact, obs, dyn, ref, out)
            _check_against_tasks(tasks, builder, obs, dyn, ref, out)
            limit = tasks.force.integral_limit_n / tasks.force.ki_per_s
            clamped += int(np.sum(np.abs(out.integral) == limit))
        assert clamped > 0 or not contact.n_c, "the anti-windup clamp was never reached"


def test_outer_loop_clamps_a_nan_reading_like_the_task(arm_model: ArmModel, rng: np.random.Generator) -> None:
    contact = CONTACTS["normal"]
    tasks = _random_tasks(rng, integral_limit_n=0.5)
    tasks.force.resize(contact.n_c)
    builder = InverseDynamicsQp(arm_model.n, contact, arm_model.n + 5, arm_model.tau_limit_nm, 25.0)
    out = Compiled.allocate(contact, arm_model.n)
    obs, dyn, ref = _random_tick(arm_model, rng, contact, known_normal=False)
    obs.wrench_world[2] = np.nan
    _run_compiled(tasks, contact, obs, dyn, ref, out)
    ctx = TickContext(obs, dyn, ref, contact, 1e-3)
    ctx.B_c = builder.B_c
    v_force = np.zeros(1)
    tasks.force.virtual_input(ctx, v_force)
    np.testing.assert_array_equal(out.integral, tasks.force.integral_ns)  # both at −limit
    assert out.integral[0] == -0.5 / tasks.force.ki_per_s
    assert np.isnan(out.v_force[0]) and np.isnan(v_force[0])


def test_outer_loop_refuses_a_force_reference_shorter_than_the_contact(
    arm_model: ArmModel, rng: np.random.Generator
) -> None:
    contact = CONTACTS["face"]
    tasks = _random_tasks(rng, integral_limit_n=0.5)
    obs, dyn, ref = _random_tick(arm_model, rng, contact, known_normal=False)
    ref.force_n = np.ones(1)
    with pytest.raises(IndexError):
        _run_compiled(tasks, contact, obs, dyn, ref, Compiled.allocate(contact, arm_model.n))
