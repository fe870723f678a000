"""The inverse-dynamics QP: constraints hold, the solvers agree, failures are named."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import ControllerConfig, ForceMotionController
from controller.dynamics import ArmModel
from controller.errors import QpError, UnknownChoice
from controller.qp import SOLVERS, ContactModel, make_solver
from controller.qp.solution import SolveStatus
from controller.robots.base import Observation
from controller.tasks import References
from tests.controller.conftest import random_configuration


def _observation(model: ArmModel, q: np.ndarray, dq: np.ndarray, pressing_n: float) -> Observation:
    T = model.tip_pose(q)
    wrench = np.zeros(6)
    wrench[:3] = -pressing_n * T[:3, 2]  # the surface pushes back along -z_E
    return Observation(time_s=0.0, q_rad=q, dq_rad_s=dq, T_world_probe=T, wrench_world=wrench)


def _references(model: ArmModel, q: np.ndarray, contact: ContactModel, rng: np.random.Generator) -> References:
    T = model.tip_pose(q)
    return References(
        q_rad=q.copy(),
        p_m=T[:3, 3] + rng.normal(0, 0.002, 3),
        dp_m_s=np.array([0.0, 0.0, 0.05]),
        R=T[:3, :3],
        force_n=np.r_[12.0, np.zeros(contact.n_c - 1)] if contact.n_c else np.zeros(0),
        sliding_dir_world=np.array([0.0, 0.0, 1.0]),
    )


@pytest.mark.parametrize("contact", [ContactModel.normal(0.3), ContactModel.face(0.3), ContactModel.free()], ids=str)
def test_solution_satisfies_the_contact_constraint_bounds_and_cone(
    arm_model: ArmModel, rng: np.random.Generator, contact: ContactModel
) -> None:
    controller = ForceMotionController(arm_model, contact)
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dq = rng.uniform(-0.3, 0.3, 6)
        out = controller.step(_observation(arm_model, q, dq, 10.0), _references(arm_model, q, contact, rng), 1e-3)
        u = out.solution.u
        problem = controller.builder.problem
        assert out.solution.status is SolveStatus.OPTIMAL
        assert np.all(u >= problem.lb - 1e-9) and np.all(u <= problem.ub + 1e-9)
        if contact.n_c:
            np.testing.assert_allclose(problem.E @ u, problem.e, atol=1e-8)
            assert np.all(contact.C @ u[6:] <= 1e-9)
            # The constraint in the robot's own terms: J_c q̈ + J̇_c q̇ = 0 with q̈ = X u + Γ.
            dyn = arm_model.update(q, dq)
            J_c, dJdq_c = contact.B_c.T @ dyn.J_local, contact.B_c.T @ dyn.dJdq_local
            np.testing.assert_allclose(J_c @ out.action.ddq_rad_s2 + dJdq_c, 0.0, atol=1e-8)


def test_commanded_torque_realises_the_predicted_acceleration(arm_model: ArmModel, rng: np.random.Generator) -> None:
    """(11d): τ = M q̈ + h − J_Eᵀ W_c f_c, with friction folded into W_c."""
    contact = ContactModel.normal(0.4)
    controller = ForceMotionController(arm_model, contact)
    q = random_configuration(arm_model, rng)
    dq = rng.uniform(-0.3, 0.3, 6)
    out = controller.step(_observation(arm_model, q, dq, 8.0), _references(arm_model, q, contact, rng), 1e-3)
    dyn = arm_model.update(q, dq)
    W_c = controller.builder.W_c
    lhs = arm_model.mass_matrix(q) @ out.action.ddq_rad_s2 + dyn.h
    np.testing.assert_allclose(lhs, out.action.tau_nm + dyn.J_local.T @ (W_c @ out.force_command), atol=1e-8)
    # Friction opposes the sliding direction (+z world) with μ times the normal force.
    R = arm_model.tip_pose(q)[:3, :3]
    friction_world = R @ (W_c[:3, 0] - contact.B_c[:3, 0]) * out.force_command[0]
    slide = np.array([0.0, 0.0, 1.0])
    in_plane = slide - (slide @ R[:, 2]) * R[:, 2]
    np.testing.assert_allclose(
        friction_world, -0.4 * out.force_command[0] * in_plane / np.linalg.norm(in_plane), atol=1e-9
    )


def test_solvers_agree_on_the_same_problem(arm_model: ArmModel, rng: np.random.Generator) -> None:
    contact = ContactModel.face(0.1)
    controller = ForceMotionController(arm_model, contact)
    q = random_configuration(arm_model, rng)
    controller.step(_observation(arm_model, q, np.zeros(6), 10.0), _references(arm_model, q, contact, rng), 1e-3)
    problem = controller.builder.problem
    reference = make_solver("quadprog").solve(problem)
    for name in SOLVERS:
        solution = make_solver(name).solve(problem)
        assert solution.status.ok, name
        tolerance = 1e-4 if name == "osqp" else 1e-8  # OSQP is first order
        np.testing.assert_allclose(
            solution.u, reference.u, atol=tolerance * max(1.0, np.abs(reference.u).max()), err_msg=name
        )
        assert solution.solve_time_us > 0


def test_warm_started_daqp_matches_a_cold_solve(arm_model: ArmModel, rng: np.random.Generator) -> None:
    contact = ContactModel.normal(0.1)
    controller = ForceMotionController(arm_model, contact)
    q = random_configuration(arm_model, rng)
    for _ in range(3):
        out = controller.step(
            _observation(arm_model, q, np.zeros(6), 10.0), _references(arm_model, q, contact, rng), 1e-3
        )
    cold = make_solver("daqp").solve(controller.builder.problem)
    np.testing.assert_allclose(out.solution.u, cold.u, atol=1e-9)


def test_non_finite_input_is_a_named_failure_never_a_zero_torque(arm_model: ArmModel, rng: np.random.Generator) -> None:
    contact = ContactModel.normal(0.1)
    controller = ForceMotionController(arm_model, contact)
    q = random_configuration(arm_model, rng)
    obs = _observation(arm_model, q, np.zeros(6), 10.0)
    bad = Observation(obs.time_s, obs.q_rad, obs.dq_rad_s, obs.T_world_probe, np.full(6, np.nan))
    with pytest.raises(QpError, match="non_finite_input") as error:
        controller.step(bad, _references(arm_model, q, contact, rng), 1e-3)
    assert error.value.status is SolveStatus.NON_FINITE_INPUT


def test_unsolvable_qp_is_reported_infeasible(arm_model: ArmModel, rng: np.random.Generator) -> None:
    """Contradictory bounds (force must lie in an empty interval) make every solver say so."""
    contact = ContactModel.normal(0.0)
    controller = ForceMotionController(arm_model, contact)
    q = random_configuration(arm_model, rng)
    controller.step(_observation(arm_model, q, np.zeros(6), 10.0), _references(arm_model, q, contact, rng), 1e-3)
    problem = controller.builder.problem
    problem.lb[6], problem.ub[6] = 5.0, 1.0
    for name in ("daqp", "quadprog", "proxsuite"):
        assert not make_solver(name).solve(problem).status.ok, name


def test_unknown_solver_names_the_allowed_ones() -> None:
    with pytest.raises(UnknownChoice, match="allowed: daqp, proxsuite, quadprog, osqp"):
        make_solver("cplex")
    with pytest.raises(UnknownChoice, match="solver='cplex'"):
        ControllerConfig(solver="cplex")
