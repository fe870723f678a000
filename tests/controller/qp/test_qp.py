"""The inverse-dynamics QP: constraints hold, the solvers agree, failures are named."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import ControllerConfig, ForceMotionController
from controller.control.controller import ControlOutput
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


def _under_commanded_force(
    arm_model: ArmModel, q: np.ndarray, dq: np.ndarray, controller: ForceMotionController, out: ControlOutput
) -> np.ndarray:
    """q̈ the command gives if the skin pushed with exactly f_c (the action's q̈ is under the measured force when
    the controller plans with it)."""
    if not controller.contact.n_c or not controller.config.motion_under_measured_force:
        return out.action.ddq_rad_s2
    dyn = arm_model.update(q, dq)
    W_c = controller.builder.W_c
    error_n = out.force_command[0] - out.force_measured[0]  # the normal force; the face's moments are as commanded
    return out.action.ddq_rad_s2 + dyn.M_inv @ dyn.J_local.T @ (W_c[:, 0] * error_n)


@pytest.mark.parametrize("measured", [False, True], ids=["commanded-force", "measured-force"])
@pytest.mark.parametrize("contact", [ContactModel.normal(0.3), ContactModel.face(0.3), ContactModel.free()], ids=str)
def test_solution_satisfies_the_contact_constraint_bounds_and_cone(
    arm_model: ArmModel, rng: np.random.Generator, contact: ContactModel, measured: bool
) -> None:
    controller = ForceMotionController(arm_model, contact, ControllerConfig(motion_under_measured_force=measured))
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
            # The constraint in the robot's own terms: J_c q̈ + J̇_c q̇ = 0 with q̈ under the commanded force.
            ddq = _under_commanded_force(arm_model, q, dq, controller, out)
            dyn = arm_model.update(q, dq)
            J_c, dJdq_c = contact.B_c.T @ dyn.J_local, contact.B_c.T @ dyn.dJdq_local
            np.testing.assert_allclose(J_c @ ddq + dJdq_c, 0.0, atol=1e-8)


@pytest.mark.parametrize("measured", [False, True], ids=["commanded-force", "measured-force"])
def test_commanded_torque_realises_the_predicted_acceleration(
    arm_model: ArmModel, rng: np.random.Generator, measured: bool
) -> None:
    """(11d): M q̈ + h = τ + J_Eᵀ W_c f, with friction folded into W_c; f is the commanded f_c, or the measured
    force when the controller plans the motion under it (then q̈ is what the arm does under the force it feels)."""
    contact = ContactModel.normal(0.4)
    controller = ForceMotionController(arm_model, contact, ControllerConfig(motion_under_measured_force=measured))
    q = random_configuration(arm_model, rng)
    dq = rng.uniform(-0.3, 0.3, 6)
    out = controller.step(_observation(arm_model, q, dq, 8.0), _references(arm_model, q, contact, rng), 1e-3)
    dyn = arm_model.update(q, dq)
    W_c = controller.builder.W_c
    lhs = arm_model.mass_matrix(q) @ out.action.ddq_rad_s2 + dyn.h
    f = out.force_measured if measured else out.force_command
    assert abs(out.force_measured[0] - out.force_command[0]) > 1.0  # the two predictions differ here
    np.testing.assert_allclose(lhs, out.action.tau_nm + dyn.J_local.T @ (W_c @ f), atol=1e-8)
    # Friction opposes the sliding direction (+z world) with μ times the normal force.
    R = arm_model.tip_pose(q)[:3, :3]
    friction_world = R @ (W_c[:3, 0] - contact.B_c[:3, 0]) * out.force_command[0]
    slide = np.array([0.0, 0.0, 1.0])
    in_plane = slide - (slide @ R[:, 2]) * R[:, 2]
    np.testing.assert_allclose(
        friction_world, -0.4 * out.force_command[0] * in_plane / np.linalg.norm(in_plane), atol=1e-9
    )


def test_a_force_error_moves_the_probe_along_the_normal_only(arm_model: ArmModel, rng: np.random.Generator) -> None:
    """The skin pushes with 20 N while the controller commands less (a patient lifting into the probe). Planned under
    the measured force, what the arm does under that push is the QP's plan: the position and orientation tasks get
    the accelerations the QP chose for them and the force error accelerates the tip along the normal, through the
    arm's own mobility. Planned under the commanded force, the same push moves the tip sideways and tips it, off
    the plan, through the arm's operational-space inertia."""
    contact = ContactModel.normal(0.3)
    n, k = 6, contact.n_u_linear
    rows = slice(n, n + k + 3)  # the position and orientation tasks' rows
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dq = rng.uniform(-0.3, 0.3, 6)
        refs = _references(arm_model, q, contact, rng)
        refs.force_n = np.array([9.0])
        obs = _observation(arm_model, q, dq, 20.0)
        off_plan = {}
        for measured in (True, False):
            config = ControllerConfig(motion_under_measured_force=measured)
            controller = ForceMotionController(arm_model, contact, config)
            out = controller.step(obs, refs, 1e-3)
            dyn = arm_model.update(q, dq)
            W_c = controller.builder.W_c
            # What the arm does under the skin's real push: M q̈ + h = τ + J_Eᵀ W_c f_measured.
            ddq = dyn.M_inv @ (out.action.tau_nm - dyn.h + dyn.J_local.T @ (W_c @ out.force_measured))
            S = controller.builder.S[rows]
            off_plan[measured] = float(np.abs(S @ (ddq - out.action.ddq_rad_s2)).max())  # [m/s² | rad/s²]
            if measured:
                J_c = contact.B_c.T @ dyn.J_local
                mobility = float((J_c @ dyn.M_inv @ dyn.J_local.T @ W_c[:, 0])[0])  # [m/s² per N] along the normal
                normal_acc = float((J_c @ ddq)[0] + contact.B_c[:, 0] @ dyn.dJdq_local)
                error_n = out.force_measured[0] - out.force_command[0]
                assert error_n > 5.0 and normal_acc == pytest.approx(mobility * error_n, rel=1e-6)  # away from the skin
        assert off_plan[True] < 1e-9, off_plan
        assert off_plan[False] > 0.5, off_plan  # the coupling the measured-force plan removes


def test_the_skins_torsion_about_the_probe_axis_is_paid_in_torque_not_in_orientation(
    arm_model: ArmModel, rng: np.random.Generator
) -> None:
    """The skin twists the probe about its own axis with 10 mN·m (friction over a face pressed off-centre, as on a
    far-lateral sweep). Planned under the measured wrench, what the arm does under that twist is the QP's plan; not
    planned for, the twist turns the probe about its axis by tens of rad/s², more than the command filter's joint
    acceleration limit leaves the orientation task to fight it with."""
    contact = ContactModel.normal(0.05)
    n, k = 6, contact.n_u_linear
    orientation = slice(n + k, n + k + 3)
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dq = rng.uniform(-0.3, 0.3, 6)
        refs = _references(arm_model, q, contact, rng)
        obs = _observation(arm_model, q, dq, 12.0)
        twist_nm = 0.010
        obs.wrench_world[3:] = twist_nm * obs.T_world_probe[:3, 2]
        off_plan = {}
        for measured in (True, False):
            controller = ForceMotionController(
                arm_model, contact, ControllerConfig(motion_under_measured_force=measured)
            )
            out = controller.step(obs, refs, 1e-3)
            dyn = arm_model.update(q, dq)
            W_c = controller.builder.W_c
            wrench_tip = W_c @ out.force_measured + np.r_[0.0, 0.0, 0.0, 0.0, 0.0, twist_nm]
            ddq = dyn.M_inv @ (out.action.tau_nm - dyn.h + dyn.J_local.T @ wrench_tip)
            S = controller.builder.S
            off_plan[measured] = float(np.abs(S[orientation] @ (ddq - out.action.ddq_rad_s2)).max())  # [rad/s²]
        assert off_plan[True] < 1e-6, off_plan
        assert off_plan[False] > 5.0, off_plan


def test_a_reading_beyond_the_force_bound_is_planned_at_the_bound(
    arm_model: ArmModel, rng: np.random.Generator
) -> None:
    """A saturated or faulty sensor (300 N) must not become a 300 N compensating torque: the plan takes at most the
    force the QP may command (``force_max_n``)."""
    contact = ContactModel.normal(0.3)
    q = random_configuration(arm_model, rng)
    dq = rng.uniform(-0.3, 0.3, 6)
    refs = _references(arm_model, q, contact, rng)
    taus = {}
    for pressing_n in (ControllerConfig().force_max_n, 300.0):
        controller = ForceMotionController(arm_model, contact)
        controller.force.kp = controller.force.ki_per_s = 0.0  # the same command from both readings
        taus[pressing_n] = controller.step(_observation(arm_model, q, dq, pressing_n), refs, 1e-3).action.tau_nm
    np.testing.assert_allclose(taus[300.0], taus[ControllerConfig().force_max_n], atol=1e-9)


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
