from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.dynamics import ArmModel
from controller.qp import ContactModel
from controller.robots.base import Observation
from controller.tasks import ContactForceTask, OrientationTask, PositionTask, References, TickContext, rotation_error


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3))


def test_rotation_error_is_the_small_rotation_towards_the_desired(rng: np.random.Generator) -> None:
    for _ in range(20):
        R = _random_rotation(rng)
        delta = rng.normal(scale=1e-4, size=3)
        np.testing.assert_allclose(rotation_error(R, R @ pin.exp3(delta)), delta, atol=1e-10)
        np.testing.assert_allclose(rotation_error(R, R), 0.0, atol=1e-15)


def _context(
    model: ArmModel, q: np.ndarray, ref: References, contact: ContactModel, wrench: np.ndarray | None = None
) -> TickContext:
    dyn = model.update(q, np.zeros(6))
    obs = Observation(0.0, q, np.zeros(6), model.tip_pose(q), np.zeros(6) if wrench is None else wrench)
    ctx = TickContext(obs, dyn, ref, contact, 1e-3)
    ctx.U_world = obs.T_world_probe[:3, :3] @ contact.B_u_linear
    ctx.twist_world = dyn.J_world @ obs.dq_rad_s
    ctx.B_c = contact.B_c.copy()  # the controller's builder owns it (and turns its normal column to the skin)
    return ctx


def test_orientation_task_accelerates_towards_the_desired_orientation(
    arm_model: ArmModel, rng: np.random.Generator
) -> None:
    q = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3])
    T = arm_model.tip_pose(q)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    ref = References(R=pin.exp3(0.1 * axis) @ T[:3, :3])  # desired: 0.1 rad about a world axis
    task = OrientationTask(kp_per_s2=100.0, kd_per_s=20.0, weight=1.0)
    out = np.zeros(3)
    task.virtual_input(_context(arm_model, q, ref, ContactModel.free()), out)
    assert out @ axis > 0.9 * np.linalg.norm(out)  # along the world axis of the needed rotation
    assert np.linalg.norm(out) == pytest.approx(100.0 * np.sin(0.1), rel=1e-6)


def test_position_task_acts_only_along_the_free_directions(arm_model: ArmModel) -> None:
    q = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3])
    T = arm_model.tip_pose(q)
    ref = References(p_m=T[:3, 3] + 0.01 * T[:3, 2] + 0.002 * T[:3, 0])  # 10 mm along the normal, 2 mm along x_E
    task = PositionTask(400.0, 40.0, 1.0)
    contact = ContactModel.normal()
    out = np.zeros(task.dim(contact))
    task.virtual_input(_context(arm_model, q, ref, contact), out)
    np.testing.assert_allclose(out, [400.0 * 0.002, 0.0], atol=1e-9)  # the normal error is the force task's


def test_position_gains_from_physical_impedance() -> None:
    task = PositionTask(0.0, 0.0, 1.0)
    task.set_impedance(np.diag([1000.0, 500.0, 200.0]), np.diag([60.0, 40.0, 20.0]), apparent_mass_kg=2.0)
    np.testing.assert_allclose(np.diag(task.K_P), [500.0, 250.0, 100.0])
    np.testing.assert_allclose(np.diag(task.K_D), [30.0, 20.0, 10.0])


def test_force_task_is_pi_with_clamped_integral(arm_model: ArmModel) -> None:
    q = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3])
    T = arm_model.tip_pose(q)
    contact = ContactModel.normal()
    measured_n = 12.0
    wrench = np.r_[-measured_n * T[:3, 2], np.zeros(3)]
    ref = References(force_n=np.array([10.0]))
    task = ContactForceTask(kp=1.0, ki_per_s=50.0, weight=1.0, integral_limit_n=0.5)
    ctx = _context(arm_model, q, ref, contact, wrench)
    out = np.zeros(1)
    task.virtual_input(ctx, out)
    assert task.measured[0] == pytest.approx(measured_n)
    assert out[0] == pytest.approx(10.0 - 1.0 * 2.0 - 50.0 * 2.0 * 1e-3)
    for _ in range(1000):
        task.virtual_input(ctx, out)
    assert 50.0 * task.integral_ns[0] == pytest.approx(0.5)  # anti-windup limit
    assert out[0] == pytest.approx(10.0 - 2.0 - 0.5)


def test_compiled_task_arithmetic_matches_numpy(rng: np.random.Generator) -> None:
    from controller.tasks.kernels import orientation_pd, projected_pd, projected_rows, wrench_in_basis

    K_P, K_D = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    p, p_d, v, v_d, a_d = (rng.normal(size=3) for _ in range(5))
    U = np.linalg.qr(rng.normal(size=(3, 2)))[0]  # free directions: orthonormal columns, as R B_u
    P = U @ U.T
    out = np.zeros(2)
    projected_pd(K_P, K_D, p, p_d, v, v_d, a_d, U, out)
    np.testing.assert_allclose(out, U.T @ (a_d - K_D @ P @ (v - v_d) - K_P @ P @ (p - p_d)), atol=1e-12)
    J, dJdq = rng.normal(size=(6, 6)), rng.normal(size=6)
    S, d = np.zeros((2, 6)), np.zeros(2)
    projected_rows(U, J, dJdq, S, d)
    np.testing.assert_allclose(S, U.T @ J[:3], atol=1e-12)
    np.testing.assert_allclose(d, U.T @ dJdq[:3], atol=1e-12)
    R, R_d = _random_rotation(rng), _random_rotation(rng)
    omega, omega_d, domega_d = (rng.normal(size=3) for _ in range(3))
    out3 = np.zeros(3)
    orientation_pd(K_P, K_D, R, R_d, omega, omega_d, domega_d, out3)
    expected = domega_d - K_D @ (omega - omega_d) + K_P @ (R @ rotation_error(R, R_d))
    np.testing.assert_allclose(out3, expected, atol=1e-12)
    w, B_c = rng.normal(size=6), ContactModel.face().B_c
    measured = np.zeros(3)
    wrench_in_basis(R, w, np.ascontiguousarray(B_c), measured)
    np.testing.assert_allclose(measured, B_c.T @ np.r_[R.T @ w[:3], R.T @ w[3:]], atol=1e-12)


def test_an_error_along_the_constrained_direction_gives_no_push_along_the_free_ones(rng: np.random.Generator) -> None:
    # A learned stiffness is anisotropic in world axes; the probe sits below its surface reference by the tissue's
    # indentation. That normal error must not become a tangential push through K's normal–tangential terms.
    from controller.tasks.kernels import projected_pd

    A = rng.normal(size=(3, 3))
    K_P = 1000.0 * (A @ A.T + np.eye(3))  # symmetric positive definite with off-diagonal terms
    K_D = 40.0 * (A @ A.T + np.eye(3))
    U = np.linalg.qr(rng.normal(size=(3, 2)))[0]
    normal = np.cross(U[:, 0], U[:, 1])
    p_d, v_d, a_d = rng.normal(size=3), np.zeros(3), np.zeros(3)
    out = np.zeros(2)
    projected_pd(K_P, K_D, p_d + 0.005 * normal, p_d, v_d + 0.002 * normal, v_d, a_d, U, out)
    np.testing.assert_allclose(out, 0.0, atol=1e-12)
    assert np.abs(U.T @ K_P @ (0.005 * normal)).max() > 0.1  # the unprojected form would have pushed


def test_posture_force_and_context_kernels_match_numpy(rng: np.random.Generator) -> None:
    """The readable formulas the task classes used to spell out in Python, against the kernels they now call."""
    from controller.tasks.kernels import clamped_pi, joint_pd, tick_context

    q, q_d, dq, dq_d, ddq_d = (rng.normal(size=6) for _ in range(5))
    out6 = np.zeros(6)
    for kp in (0.0, 7.5):
        joint_pd(kp, 2.5, q, q_d, dq, dq_d, ddq_d, out6)
        np.testing.assert_allclose(out6, ddq_d + 2.5 * (dq_d - dq) - kp * (q - q_d), rtol=0, atol=1e-12)
    kp, ki, dt, limit = 1.5, 40.0, 1e-3, 0.01
    integral, out3 = rng.uniform(-0.011, 0.011, size=3), np.zeros(3)
    measured, reference = rng.normal(10.0, 3.0, size=3), rng.normal(10.0, 3.0, size=3)
    expected_integral = np.clip(integral + (measured - reference) * dt, -limit, limit)
    clamped_pi(kp, ki, limit, measured, reference, dt, integral, out3)
    np.testing.assert_allclose(integral, expected_integral, rtol=0, atol=1e-15)
    expected = reference - kp * (measured - reference) - ki * expected_integral
    np.testing.assert_allclose(out3, expected, rtol=0, atol=1e-12)
    R, B_u, J = _random_rotation(rng), np.eye(3)[:, :2], rng.normal(size=(6, 6))
    U, twist = np.zeros((3, 2)), np.zeros(6)
    tick_context(R, B_u, J, dq, U, twist)
    np.testing.assert_allclose(U, R @ B_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(twist, J @ dq, rtol=0, atol=1e-12)


def test_task_gains_are_views_of_one_buffer() -> None:
    """What the controller relies on: writing a task's gains writes the flat buffer the compiled loop reads."""
    from controller.tasks import PostureTask
    from controller.tasks.layout import GAINS

    gains = np.zeros(GAINS.size)
    posture = PostureTask(1.0, 2.0, 1e-3, gains=GAINS.posture.of(gains))
    position = PositionTask(400.0, 40.0, 1.0, gains=GAINS.position.of(gains))
    orientation = OrientationTask(300.0, 30.0, 1.0, gains=GAINS.orientation.of(gains))
    force = ContactForceTask(1.0, 50.0, 1.0, integral_limit_n=5.0, gains=GAINS.force.of(gains))
    np.testing.assert_array_equal(gains[GAINS.posture.offset : GAINS.posture.stop], [1.0, 2.0])
    np.testing.assert_array_equal(GAINS.orientation.of(gains)[0], 300.0 * np.eye(3))
    position.set_impedance(np.diag([800.0, 600.0, 400.0]), np.diag([80.0, 60.0, 40.0]), 2.0)
    np.testing.assert_array_equal(GAINS.position.of(gains)[0], np.diag([400.0, 300.0, 200.0]))
    np.testing.assert_array_equal(GAINS.position.of(gains)[1], np.diag([40.0, 30.0, 20.0]))
    orientation.K_D = np.full((3, 3), 0.5)  # assignment copies into the buffer; the view stays
    np.testing.assert_array_equal(GAINS.orientation.of(gains)[1], 0.5)
    posture.kp_per_s2, force.ki_per_s = 5, 20.0
    assert gains[GAINS.posture.offset] == 5.0 and posture.kp_per_s2 == 5.0
    np.testing.assert_array_equal(GAINS.force.of(gains), [1.0, 20.0, 5.0])
    assert force.integral_limit_ns() == pytest.approx(5.0 / 20.0)


def test_a_gain_block_of_the_wrong_shape_is_refused() -> None:
    from controller.errors import ConfigError

    with pytest.raises(ConfigError, match=r"position gains have shape \(9,\)"):
        PositionTask(400.0, 40.0, 1.0, gains=np.zeros(9))
