"""Teach mode on SimRobot and the 20 Hz recorder: gravity-compensated, follows the guide, presses as asked."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from controller.dynamics import ArmModel
from controller.impedance.back import ParametricBack, default_phantom_back
from controller.impedance.expert import ExpertConfig, SimulatedExpert
from controller.impedance.fit import fit_gains
from controller.impedance.recorder import DemoRecorder
from controller.impedance.teach import (
    Q_SEED_DOWN_RAD,
    SimScene,
    SimTeachSession,
    back_scene,
    record_sim_demonstration,
)
from controller.robots.config import SimConfig
from controller.robots.sim import SimRobot
from controller.robots.teach import TeachableRobot


@pytest.fixture
def free_session() -> Iterator[SimTeachSession]:
    robot = SimRobot(SimConfig())
    robot.connect()
    try:
        yield SimTeachSession(robot, ArmModel())
    finally:
        robot.disconnect()


def _pose_in_front(model: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])  # probe pointing down
    T[:3, 3] = (0.40, 0.0, 0.30)
    ik = model.inverse_kinematics(T, Q_SEED_DOWN_RAD)
    assert ik.converged
    return T, ik.q_rad


def test_session_is_a_teachable_robot(free_session: SimTeachSession) -> None:
    assert isinstance(free_session, TeachableRobot)


def test_gravity_compensated_arm_stays_where_it_is_left(free_session: SimTeachSession) -> None:
    T, q = _pose_in_front(free_session.model)
    free_session.robot.reset_joint_state(q)
    free_session.enter_teach_mode()  # the guide target starts at the current pose
    for _ in range(1000):
        obs = free_session.teach_step()
    assert np.linalg.norm(obs.p_world_probe_m - T[:3, 3]) < 1e-4
    assert np.max(np.abs(obs.dq_rad_s)) < 1e-3


def test_arm_follows_a_moving_guide_in_the_face_plane(free_session: SimTeachSession) -> None:
    T, q = _pose_in_front(free_session.model)
    free_session.robot.reset_joint_state(q)
    free_session.enter_teach_mode()
    errors = []
    for k in range(2000):
        target = T.copy()
        target[:3, 3] += (0.025 * np.sin(np.pi * k / 2000), 0.03 * k / 2000, 0.0)  # ≤ 5 cm/s, like a sweep
        free_session.set_guide_target(target)
        obs = free_session.teach_step()
        error = obs.p_world_probe_m - target[:3, 3]
        axis = obs.R_world_probe[:, 2]
        errors.append(np.linalg.norm(error - (axis @ error) * axis))  # along its axis the hand presses instead
    # A spring–damper hand lags by (kd / kp)·v = 0.04 s × 0.05 m/s = 2 mm at most.
    assert max(errors[500:]) < 0.003


def test_recorder_samples_at_20_hz_with_the_model_twist(free_session: SimTeachSession) -> None:
    T, q = _pose_in_front(free_session.model)
    free_session.robot.reset_joint_state(q)
    free_session.enter_teach_mode()
    recorder = DemoRecorder(model=free_session.model)
    for k in range(1001):
        target = T.copy()
        target[1, 3] += 0.04 * k / 1000
        free_session.set_guide_target(target)
        recorder.observe(free_session.teach_step())
    from controller.impedance.demonstration import Provenance

    demo = recorder.finish("teach-000", Provenance(source="teach", robot="sim:xarm6"))
    assert demo.n_samples == 21
    np.testing.assert_allclose(np.diff(demo.time_s), 0.05, atol=1e-9)
    fd = np.gradient(demo.p_world_probe_m, demo.time_s, axis=0)
    np.testing.assert_allclose(demo.v_world_probe_m_s[2:-2], fd[2:-2], atol=5e-3)


@pytest.fixture(scope="module")
def phantom_scene() -> Iterator[tuple[SimScene, SimulatedExpert]]:
    back = default_phantom_back()
    expert = SimulatedExpert(back=back, seed=2, config=ExpertConfig(duration_s=2.0))
    scene = back_scene(back, expert.T_world_P)
    scene.robot.connect()
    try:
        yield scene, expert
    finally:
        scene.robot.disconnect()


def test_recorded_demonstration_on_the_phantom(phantom_scene: tuple[SimScene, SimulatedExpert]) -> None:
    scene, expert = phantom_scene
    session = SimTeachSession(scene.robot, scene.model)
    demo = record_sim_demonstration(session, expert, 0, phantom_name="demo-right-thoracic-25")
    demo.validate()
    assert demo.n_samples == int(np.floor(expert.duration_s(0) * 20 + 1e-9)) + 1
    assert demo.provenance.robot == "sim:xarm6-teach"
    pressing_n = -np.einsum("ni,ni->n", demo.R_world_probe[:, :, 2], demo.wrench_world[:, :3])
    _, hand_force_n = expert.guide_trajectory(0, demo.time_s)
    assert abs(np.median(pressing_n) - np.median(hand_force_n)) < 2.0  # the hand's ~10 N reaches the back
    hand, _ = expert.guide_trajectory(0, demo.time_s)
    lateral = expert.T_world_P[:3, 0]
    lateral_error_m = (demo.p_world_probe_m - hand[:, :3, 3]) @ lateral
    assert np.median(np.abs(lateral_error_m)) < 0.003


@pytest.mark.slow
def test_teach_mode_demonstrations_give_stiffer_gains_over_soft_tissue() -> None:
    # The full path: the expert guides the simulated arm over the parametric back, 5 times, then the fit.
    back = ParametricBack()
    expert = SimulatedExpert(back=back, seed=0)
    scene = back_scene(back, expert.T_world_P)
    scene.robot.connect()
    try:
        session = SimTeachSession(scene.robot, scene.model)
        demos = [record_sim_demonstration(session, expert, m, phantom_name="parametric-back") for m in range(5)]
    finally:
        scene.robot.disconnect()
    model = fit_gains(demos)
    T_pw = np.linalg.inv(expert.T_world_P)
    y_patient = (model.quantities["position"].gmr.mean @ T_pw[:3, :3].T + T_pw[:3, 3])[:, 1]
    soft, bony = back.bony_weight(y_patient) == 0.0, back.bony_weight(y_patient) == 1.0
    lateral = expert.T_world_P[:3, 0]
    K_lateral = np.einsum("i,tij,j->t", lateral, model.schedule.table[:, 0], lateral)
    assert np.median(K_lateral[soft]) > 1.3 * np.median(K_lateral[bony])
    K_R_softest = np.linalg.eigvalsh(model.schedule.table[:, 2])[:, 0]
    assert np.median(K_R_softest[soft]) > 1.5 * np.median(K_R_softest[bony])
