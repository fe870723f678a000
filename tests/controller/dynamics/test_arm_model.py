from __future__ import annotations

import numpy as np
import pinocchio as pin

from controller.dynamics import ArmModel
from tests.controller.conftest import random_configuration


def test_probe_jacobian_matches_finite_difference(arm_model: ArmModel, rng: np.random.Generator) -> None:
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dq = rng.standard_normal(6)
        eps = 1e-7
        T0, T1 = arm_model.tip_pose(q), arm_model.tip_pose(q + eps * dq)
        J = arm_model.tip_jacobian(q)
        np.testing.assert_allclose(J[:3] @ dq, (T1[:3, 3] - T0[:3, 3]) / eps, atol=1e-5)
        omega = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / eps  # world angular velocity
        np.testing.assert_allclose(J[3:] @ dq, omega, atol=1e-5)


def test_dJdq_matches_finite_difference_of_J_qdot(arm_model: ArmModel, rng: np.random.Generator) -> None:
    """J̇q̇ is d/dt (J q̇) along q(t) with q̈ = 0: central differences, in both frames."""
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dq = rng.uniform(-1.0, 1.0, 6)
        h = 1e-6
        for world in (True, False):
            plus = arm_model.tip_jacobian(q + h * dq, world=world) @ dq
            minus = arm_model.tip_jacobian(q - h * dq, world=world) @ dq
            numeric = (plus - minus) / (2 * h)
            dyn = arm_model.update(q, dq)
            analytic = dyn.dJdq_world if world else dyn.dJdq_local
            np.testing.assert_allclose(analytic, numeric, atol=1e-6)


def test_update_matches_the_convenience_evaluations(arm_model: ArmModel, rng: np.random.Generator) -> None:
    q = random_configuration(arm_model, rng)
    dq = rng.uniform(-1, 1, 6)
    dyn = arm_model.update(q, dq)
    np.testing.assert_allclose(dyn.J_world, arm_model.tip_jacobian(q), atol=1e-12)
    np.testing.assert_allclose(dyn.J_local, arm_model.tip_jacobian(q, world=False), atol=1e-12)
    np.testing.assert_allclose(dyn.M_inv, np.linalg.inv(arm_model.mass_matrix(q)), rtol=1e-9, atol=1e-9)
    assert np.allclose(dyn.M_inv, dyn.M_inv.T)


def test_world_terms_equal_pinocchios_world_aligned_evaluation(arm_model: ArmModel, rng: np.random.Generator) -> None:
    """``update`` rotates the frame-E terms itself (``tip_terms``); pinocchio's LOCAL_WORLD_ALIGNED evaluation is the
    specification. Each update follows an evaluation at another q, so stale frame placements would show."""
    model, data, fid = arm_model.model, arm_model.data, arm_model.tip_frame_id
    for _ in range(5):
        arm_model.tip_pose(random_configuration(arm_model, rng))
        q, dq = random_configuration(arm_model, rng), rng.uniform(-1.5, 1.5, 6)
        dyn = arm_model.update(q, dq)
        J_world = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        dJdq_world = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED) @ dq
        dJdq_local = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL) @ dq
        np.testing.assert_allclose(dyn.J_world, J_world, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dyn.dJdq_world, dJdq_world, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dyn.dJdq_local, dJdq_local, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(dyn.M_inv, dyn.M_inv.T)


def test_base_placement_moves_the_tip(rng: np.random.Generator) -> None:
    q = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3])
    shifted = ArmModel(base_xyz_m=(0.0, 0.0, 0.4))
    np.testing.assert_allclose(shifted.tip_pose(q)[:3, 3], ArmModel().tip_pose(q)[:3, 3] + [0, 0, 0.4], atol=1e-12)


def test_inverse_kinematics_reaches_the_board_start(arm_model: ArmModel) -> None:
    from controller.experiments.board import Q_SEED_RAD, R_DESIRED

    model = ArmModel(base_xyz_m=(0.0, 0.0, 0.4))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_DESIRED, (0.6, 0.0, 0.6)
    ik = model.inverse_kinematics(T, Q_SEED_RAD)
    assert ik.converged
    np.testing.assert_allclose(model.tip_pose(ik.q_rad), T, atol=1e-8)
