"""The plant (PyBullet) and the model (pinocchio) load the same URDF and must agree."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from controller.dynamics import ArmModel
from controller.robots.base import Action
from controller.robots.sim import SimRobot
from tests.controller.conftest import random_configuration


@pytest.fixture(scope="module")
def robot() -> SimRobot:
    sim = SimRobot()
    sim.connect()
    yield sim
    sim.disconnect()


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_mass_matrix_gravity_and_coriolis_agree(robot: SimRobot, arm_model: ArmModel, rng: np.random.Generator) -> None:
    c = robot.client_id
    for _ in range(10):
        q = random_configuration(arm_model, rng)
        dq = rng.uniform(-1.5, 1.5, 6)
        M_bullet = np.asarray(pb.calculateMassMatrix(robot.robot_id, q.tolist(), physicsClientId=c))
        g_bullet = np.asarray(
            pb.calculateInverseDynamics(robot.robot_id, q.tolist(), [0.0] * 6, [0.0] * 6, physicsClientId=c)
        )
        h_bullet = np.asarray(
            pb.calculateInverseDynamics(robot.robot_id, q.tolist(), dq.tolist(), [0.0] * 6, physicsClientId=c)
        )
        g_model = arm_model.gravity_torque(q)
        dyn = arm_model.update(q, dq)
        assert _relative(arm_model.mass_matrix(q), M_bullet) < 1e-6
        assert _relative(g_model, g_bullet) < 1e-6
        assert _relative(dyn.h - g_model, h_bullet - g_bullet) < 1e-6  # Coriolis and centrifugal
        np.testing.assert_allclose(dyn.M_inv @ M_bullet, np.eye(6), atol=1e-8)


def test_probe_tip_pose_agrees(robot: SimRobot, arm_model: ArmModel, rng: np.random.Generator) -> None:
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        robot.reset_joint_state(q)
        T_bullet, T_model = robot.get_observation().T_world_probe, arm_model.tip_pose(q)
        np.testing.assert_allclose(T_bullet[:3, 3], T_model[:3, 3], atol=1e-9)
        # PyBullet reports link orientations through a quaternion kept to about single precision.
        np.testing.assert_allclose(T_bullet[:3, :3], T_model[:3, :3], atol=1e-6)


def test_ft_sensor_reads_an_applied_tip_force_gravity_compensated(robot: SimRobot, arm_model: ArmModel) -> None:
    """Hold the arm static against a known external force at the tip: the sensor must report exactly that force."""
    c = robot.client_id
    q = np.array([0.3, 0.2, -0.6, 0.4, 0.9, 0.5])
    robot.reset_joint_state(q)
    force_world = np.array([10.0, -3.0, 4.0])
    tip = arm_model.tip_pose(q)[:3, 3]
    J = arm_model.tip_jacobian(q)
    tau = arm_model.gravity_torque(q) - J[:3].T @ force_world  # static balance with the force applied
    pb.applyExternalForce(
        robot.robot_id, robot.tip_link, force_world.tolist(), tip.tolist(), pb.WORLD_FRAME, physicsClientId=c
    )
    robot.send_action(Action(tau_nm=tau, ddq_rad_s2=np.zeros(6)))  # sets the torques, then steps
    wrench = robot.get_observation().wrench_world
    np.testing.assert_allclose(wrench[:3], force_world, atol=1e-6)
    np.testing.assert_allclose(wrench[3:], np.zeros(3), atol=1e-6)  # applied at the tip: no moment about it


def test_ft_sensor_reads_zero_in_free_space(robot: SimRobot, arm_model: ArmModel) -> None:
    q = np.array([0.0, -0.3, -0.8, 0.2, -0.5, 0.3])
    robot.reset_joint_state(q)
    dyn = arm_model.update(q, np.zeros(6))
    robot.send_action(Action(tau_nm=dyn.h.copy(), ddq_rad_s2=np.zeros(6)))
    # 1e-7 N: the weight is rotated with the single-precision orientation PyBullet reports.
    np.testing.assert_allclose(robot.get_observation().wrench_world, np.zeros(6), atol=1e-6)
