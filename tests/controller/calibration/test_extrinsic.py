"""The depth camera's extrinsic calibration from touched fiducials (issue 11, "Where the back is").

The calibration in hand is off by 1 cm and 2°; six spheres seen by the simulated D435 and touched with the probe
tip (0.3 mm touch error) must bring it within 2 mm and 0.3° of the camera's true pose."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.calibration.extrinsic import SphereFinding, calibrate_camera, register_points, rotation_angle_deg
from controller.errors import CalibrationError
from controller.sensing.calibration import parse_calibration


@pytest.fixture(scope="module")
def world(phantom_dir: Path) -> Any:
    from controller.world.config import WorldConfig
    from controller.world.sim_world import SimWorld

    world = SimWorld(WorldConfig(phantom_dir=phantom_dir, rendering="inline"))
    world.robot.connect()
    yield world
    world.robot.disconnect()


@pytest.fixture(scope="module")
def off_by_1cm_2deg(world: Any) -> Any:
    from controller.calibration.simulated import perturbed
    from controller.world.depth_camera import SimDepthCamera

    return perturbed(SimDepthCamera(world).nominal_calibration("sim"), offset_mm=10.0, angle_deg=2.0)


def test_an_extrinsic_error_of_1cm_2deg_is_recovered(world: Any, off_by_1cm_2deg: Any) -> None:
    from controller.calibration.simulated import calibrate_camera_in_sim

    run = calibrate_camera_in_sim(world, off_by_1cm_2deg)
    start_mm = 1e3 * np.linalg.norm(off_by_1cm_2deg.matrix[:3, 3] - run.T_world_camera_true[:3, 3])
    start_deg = rotation_angle_deg(run.T_world_camera_true[:3, :3], off_by_1cm_2deg.matrix[:3, :3])
    assert start_mm == pytest.approx(10.0, abs=1e-6) and start_deg == pytest.approx(2.0, abs=1e-6)
    assert len(run.result.spheres) == 6
    assert run.translation_error_mm <= 2.0, run.result.calibration
    assert run.rotation_error_deg <= 0.3, run.result.calibration
    new = run.result.calibration
    assert new.version == off_by_1cm_2deg.version + 1 and new.residual_mm < 1.5
    assert parse_calibration(new.to_json(), robot="sim") == new


def test_the_registration_is_exact_on_exact_points() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    camera = rng.uniform(-0.2, 0.2, (6, 3)) + np.array([0.0, 0.0, 0.5])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [100, -20, 35], degrees=True).as_matrix()
    T[:3, 3] = [0.4, 0.5, 0.6]
    robot = camera @ T[:3, :3].T + T[:3, 3]
    fit = register_points(robot, camera)
    np.testing.assert_allclose(fit.T_robot_camera, T, atol=1e-9)
    assert fit.residual_mm < 1e-6


def test_fiducials_in_a_line_are_refused() -> None:
    line = np.outer(np.linspace(0, 0.3, 5), [1.0, 0.2, 0.0]) + 1e-4 * np.random.default_rng(1).standard_normal((5, 3))
    with pytest.raises(CalibrationError, match="almost on a line"):
        register_points(line, line)


def test_too_few_fiducials_are_refused(off_by_1cm_2deg: Any) -> None:
    spheres = [SphereFinding(np.array([0.0, 0.0, 0.5 + i / 10]), 100, 1.0) for i in range(3)]
    with pytest.raises(CalibrationError, match="sees 3 fiducials; at least 4"):
        calibrate_camera(off_by_1cm_2deg, np.zeros((3, 3)), spheres, robot="sim")


def test_a_calibration_of_another_robot_is_refused_before_the_arm_moves(world: Any, off_by_1cm_2deg: Any) -> None:
    from controller.calibration.simulated import calibrate_camera_in_sim

    q_before = world.robot.get_observation().q_rad.copy()
    with pytest.raises(CalibrationError, match="belongs to robot 'xarm-7', not 'sim'"):
        calibrate_camera_in_sim(world, dataclasses.replace(off_by_1cm_2deg, robot="xarm-7"))
    np.testing.assert_array_equal(world.robot.get_observation().q_rad, q_before)
