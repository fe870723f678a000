from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError, ModelError, RobotError, RobotNotConnected
from controller.robots import RobotConfig, make_robot
from controller.robots.assets import XARM6_PROBE_URDF
from controller.robots.base import Action
from controller.robots.config import BoardSpec, SimConfig
from controller.robots.sim import SimRobot


def test_lifecycle_and_factory() -> None:
    robot = make_robot(RobotConfig(kind="sim"))
    assert isinstance(robot, SimRobot)
    with pytest.raises(RobotNotConnected):
        robot.get_observation()
    with robot:
        obs = robot.get_observation()
        assert obs.q_rad.shape == (6,) and obs.T_world_probe.shape == (4, 4)
        before = obs.wrench_seq
        robot.send_action(Action(tau_nm=np.zeros(6), ddq_rad_s2=np.zeros(6)))
        after = robot.get_observation()
        assert after.wrench_seq == before + 1
        assert after.time_s == pytest.approx(obs.time_s + 1e-3)
    assert not robot.is_connected
    robot.disconnect()  # twice is safe


def test_torques_are_clipped_to_effort_limits_and_nan_refused() -> None:
    with SimRobot() as robot:
        sent = robot.send_action(Action(tau_nm=np.full(6, 1e3), ddq_rad_s2=np.zeros(6)))
        np.testing.assert_allclose(sent.tau_nm, [50, 50, 32, 32, 32, 20])
        with pytest.raises(RobotError, match="non-finite"):
            robot.send_action(Action(tau_nm=np.full(6, np.nan), ddq_rad_s2=np.zeros(6)))


def test_gravity_alone_lets_the_arm_fall() -> None:
    """With the default velocity motors off, zero torque means free fall (nothing holds the arm silently)."""
    with SimRobot() as robot:
        q0 = robot.get_observation().q_rad
        for _ in range(200):
            robot.send_action(Action(tau_nm=np.zeros(6), ddq_rad_s2=np.zeros(6)))
        assert np.abs(robot.get_observation().q_rad - q0).max() > 0.05


def test_body_names_are_unique() -> None:
    board = BoardSpec(face_x_m=0.6, center_z_m=0.75)
    with SimRobot(SimConfig(base_xyz_m=(0, 0, 0.4), bodies=(board,))) as robot:
        assert robot.contact_reading("board").points == 0
        with pytest.raises(ConfigError, match="already exists"):
            robot.add_body(board)


def _penetration_at_15_n(stiffness_n_m: float) -> tuple[float, float, float]:
    from controller.experiments.board import BoardConfig, BoardExperiment

    experiment = BoardExperiment(BoardConfig(reference="step", contact_stiffness_n_m=stiffness_n_m))
    experiment.start()
    try:
        while experiment.time_s < 0:  # the settling phase presses to 15 N at the start point
            tick = experiment.step()
    finally:
        experiment.close()
    return tick.p_world_m[0] - 0.6, tick.force_contact_n, tick.force_ft_n


def test_board_contact_is_compliant_with_the_configured_stiffness() -> None:
    soft_m, soft_n, soft_ft_n = _penetration_at_15_n(3.0e4)
    stiff_m, stiff_n, _ = _penetration_at_15_n(3.0e5)
    assert soft_n == pytest.approx(15.0, abs=0.05) and stiff_n == pytest.approx(15.0, abs=0.05)
    assert soft_ft_n == pytest.approx(soft_n, abs=0.01)  # the F/T sensor and the contact witness agree
    # Four contact points at the face's corners share the load: δ ≈ F / (4 k) plus a small constant slop.
    assert soft_m - stiff_m == pytest.approx(15.0 / 4 * (1 / 3.0e4 - 1 / 3.0e5), rel=0.25)


def test_urdf_without_probe_frame_is_refused(tmp_path: Path) -> None:
    tree = ET.parse(XARM6_PROBE_URDF)
    root = tree.getroot()
    for element in list(root):
        if element.attrib.get("name") in ("probe_tip", "probe_tip_joint"):
            root.remove(element)
    broken = tmp_path / "no_tip.urdf"
    tree.write(broken)
    (tmp_path / "meshes").symlink_to(XARM6_PROBE_URDF.parent / "meshes")
    with pytest.raises(ModelError, match="probe_tip"):
        SimRobot(urdf_path=broken).connect()
    from controller.dynamics import ArmModel

    with pytest.raises(ModelError, match=r"no frame 'probe_tip'.*frames present"):
        ArmModel(urdf_path=broken)


def test_bad_time_step_is_refused() -> None:
    with pytest.raises(ConfigError, match="dt_s"):
        SimRobot(SimConfig(dt_s=0.5))


def test_sensor_reads_nothing_after_a_teleport_until_the_next_step() -> None:
    with SimRobot() as robot:
        robot.reset_joint_state(np.array([0.3, 0.2, -0.6, 0.4, 0.9, 0.5]))
        np.testing.assert_array_equal(robot.get_observation().wrench_world, np.zeros(6))
