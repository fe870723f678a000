"""The region a person clicks on the simulated depth image: on the phantom's skin, and handed to the scan's parts.

The world's truth (the phantom's skin and spinous processes) is read here to check the clicks, never by the code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.sensing.marks import DepthSnapshot, MarkRefused, point_of_click, region_from_marks
from controller.sensing.region import ScanRegion
from controller.worker.rig import NoDepthCameraDriver, RobotRecord, depth_snapshot, region_from_json, scan_job


@pytest.fixture(scope="module")
def snapshot(phantom_dir: Path) -> DepthSnapshot:
    return depth_snapshot(RobotRecord("sim"), phantom_dir=phantom_dir)


@pytest.fixture(scope="module")
def world(phantom_dir: Path):  # type: ignore[no-untyped-def]
    from controller.world import WorldConfig
    from controller.world.sim_world import SimWorld

    return SimWorld(WorldConfig(phantom_dir=phantom_dir))


def pixel_of(snapshot: DepthSnapshot, p_world_m: np.ndarray) -> tuple[float, float]:
    """Where a world point appears in the snapshot (the camera's pinhole, through its extrinsic)."""
    T_camera_world = np.linalg.inv(snapshot.T_robot_camera)
    x, y, z = T_camera_world[:3, :3] @ p_world_m + T_camera_world[:3, 3]
    k = snapshot.intrinsics
    return k.fx_px * x / z + k.cx_px, k.fy_px * y / z + k.cy_px


def skin_over(world, level: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    tip = world.truth.level(level).sp_tip_mm
    return np.asarray(world.patient_point_world_m(float(tip[0]), float(tip[1])))


@pytest.mark.parametrize("level", ["L3", "T8", "T1"])
def test_a_click_over_a_vertebra_lands_on_the_skin_there(snapshot: DepthSnapshot, world, level: str) -> None:  # type: ignore[no-untyped-def]
    truth = skin_over(world, level)
    p = np.asarray(point_of_click(snapshot, pixel_of(snapshot, truth), "start_px"))
    assert np.linalg.norm(p - truth) < 4e-3  # a pixel is ~1 mm at this distance; the depth noise ~1.5 mm
    x_mm, y_mm, _ = 1e3 * (np.linalg.inv(world.T_world_patient) @ np.r_[p, 1.0])[:3]
    skin_z = world.patient_point_world_m(float(x_mm), float(y_mm))[2]
    assert abs(p[2] - skin_z) < 3e-3  # on the skin, not above or inside it


def test_l5_to_t1_clicked_make_the_region_the_scan_is_given(snapshot: DepthSnapshot, world, phantom_dir: Path) -> None:  # type: ignore[no-untyped-def]
    from controller.sensing.marks import region_to_json

    start, end = skin_over(world, "L5"), skin_over(world, "T1")
    region = region_from_marks(snapshot, pixel_of(snapshot, start), pixel_of(snapshot, end), marked_by="tech")
    assert region.length_mm == pytest.approx(np.linalg.norm((end - start)[:2]) * 1e3, abs=6.0)
    job = scan_job(
        {
            "phantom_dir": str(phantom_dir),
            "target_force_n": 9.0,
            "region": region_to_json(region),
            "world": {"rendering": "inline"},
        }
    )
    parts = job.make_parts()
    assert parts.region == region  # the person's marks, not the simulated technician's


def test_a_click_off_the_patient_is_refused(snapshot: DepthSnapshot, world) -> None:  # type: ignore[no-untyped-def]
    on_back = pixel_of(snapshot, skin_over(world, "L5"))
    with pytest.raises(MarkRefused, match=r"end_px=\[5, 470\]: the depth camera has no depth there.*click on the back"):
        region_from_marks(snapshot, on_back, (5, 470))


def test_only_a_robot_with_a_depth_camera_driver_gives_a_snapshot(phantom_dir: Path) -> None:
    with pytest.raises(NoDepthCameraDriver, match="no depth camera driver for kind xarm yet"):
        depth_snapshot(RobotRecord("xarm", address="10.0.0.5"), phantom_dir=phantom_dir)
    with pytest.raises(ConfigError, match="no phantom on its table"):
        depth_snapshot(RobotRecord("sim"), phantom_dir=None)


def test_a_region_parameter_is_checked_field_by_field() -> None:
    good = {"start_world_m": [0.42, -0.19, 0.1], "end_world_m": [0.42, 0.2, 0.1], "start_level": "L5"}
    assert isinstance(region_from_json(good), ScanRegion)
    with pytest.raises(ConfigError, match=r"region.end_world_m=\[0.4, 0.2\] must be a point"):
        region_from_json({**good, "end_world_m": [0.4, 0.2]})
    with pytest.raises(ConfigError, match=r"unknown region field\(s\) \['colour'\]"):
        region_from_json({**good, "colour": "red"})
    with pytest.raises(ConfigError, match="the start must be the lower"):
        region_from_json({**good, "start_level": "T1", "end_level": "L5"})
