"""Bad input is refused before the robot moves, with a message that names the field and the limit."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from controller.errors import CalibrationError, RegionError, SurfaceError
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan, ScanPlanError, force_for_bmi
from controller.sensing.calibration import ProbeCalibration, parse_calibration
from controller.sensing.region import ScanRegion
from controller.world import WorldConfig, WorldError
from tests.controller.sim_parts import sim_parts


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"target_force_n": 35.0}, r"target_force_n=35.0 N is outside the allowed range 2.0–20.0 N"),
        ({"target_force_n": -1.0}, r"target_force_n=-1.0 N"),
        ({"speed_mm_s": 25.0}, r"speed_mm_s=25.0 is not allowed.*\(0, 6.0\] mm/s"),
        # At the cap itself, or with no room for the lateral corrections under it with the margin, is refused too.
        ({"speed_mm_s": 10.0}, r"speed_mm_s=10.0 is not allowed.*2.0 mm/s of lateral.*8 mm/s, 20 % under.*10.0 mm/s"),
        ({"speed_mm_s": 6.5}, r"speed_mm_s=6.5 is not allowed"),
        ({"imaging": "gpu"}, r"imaging='gpu' is not known; allowed: process, inline"),
        ({"sweep_limit_mm": 1.0}, r"sweep_limit_mm=1.0 is not allowed"),
    ],
)
def test_plan_fields_out_of_range_are_refused(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ScanPlanError, match=message):
        ScanPlan(**{"target_force_n": 9.0, **fields})  # type: ignore[arg-type]


def test_a_missing_gains_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ScanPlanError, match=r"gains_file=.*does not exist"):
        ScanPlan(target_force_n=9.0, gains_file=tmp_path / "gains.json")


def test_a_gains_file_whose_impedance_would_exceed_the_speed_cap_is_refused(tmp_path: Path) -> None:
    from controller.impedance.expert import SimulatedExpert
    from controller.impedance.fit import FitConfig, fit_gains
    from controller.impedance.gains import GainRanges
    from controller.impedance.gains_file import write_gains

    demos = SimulatedExpert(seed=0).demonstrations(4)
    write_gains(fit_gains(demos), tmp_path / "ok.json")
    ScanPlan(target_force_n=9.0, gains_file=tmp_path / "ok.json")  # accepted
    write_gains(fit_gains(demos, FitConfig(ranges=GainRanges(damping_ratio=(0.3, 0.5)))), tmp_path / "loose.json")
    with pytest.raises(ScanPlanError, match=r"loose.json: peak probe speed 1\d\.\d\d mm/s .*allowed: 0–9.50 mm/s"):
        ScanPlan(target_force_n=9.0, gains_file=tmp_path / "loose.json")


def test_a_table_without_a_phantom_is_refused(tmp_path: Path) -> None:
    with pytest.raises(WorldError, match=r"phantom_dir=.*is not a folder"):
        WorldConfig(phantom_dir=tmp_path / "nowhere")
    from controller.world.sim_world import SimWorld

    with pytest.raises(WorldError, match="phantom_dir="):
        SimWorld(WorldConfig(phantom_dir=tmp_path))


def _refused_before_moving(plan: ScanPlan, parts: object, error: type[Exception], match: str) -> None:
    robot = parts.robot  # type: ignore[attr-defined]
    with pytest.raises(error, match=match):
        ScanJob.prepared(plan, parts)  # type: ignore[arg-type]
    assert not robot.is_connected, "a refused scan leaves the robot disconnected"


def test_gains_of_another_schema_version_are_refused(tmp_path: Path) -> None:
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"schema": "sonospine.gains/0"}))
    with pytest.raises(ScanPlanError, match=r"gains_file=.*sonospine\.gains/1"):  # the plan reads it (speed check)
        ScanPlan(target_force_n=9.0, gains_file=gains, imaging="inline")


def test_a_region_marked_upside_down_or_too_short_is_refused() -> None:
    with pytest.raises(RegionError, match="the start must be the lower"):
        ScanRegion((0.4, 0.2, 0.1), (0.4, -0.2, 0.1), start_level="T1", end_level="L5")
    with pytest.raises(RegionError, match="marks are 20 mm apart"):
        ScanRegion((0.4, 0.0, 0.1), (0.4, 0.02, 0.1))
    with pytest.raises(RegionError, match="not a vertebral level"):
        ScanRegion((0.4, -0.2, 0.1), (0.4, 0.2, 0.1), start_level="L9")


def test_a_mark_off_the_back_is_refused(phantom_dir: Path) -> None:
    parts = sim_parts(phantom_dir)
    region = parts.region
    lifted = dataclasses.replace(region, start_world_m=tuple(np.add(region.start_world_m, (0.0, 0.0, 0.05))))
    plan = ScanPlan(target_force_n=9.0, imaging="inline")
    _refused_before_moving(plan, dataclasses.replace(parts, region=lifted), RegionError, r"start mark is \d+ mm off")


def test_a_depth_camera_that_does_not_see_the_back_is_refused(phantom_dir: Path) -> None:
    from controller.world import DepthCameraConfig

    away = DepthCameraConfig(eye_world_m=(0.45, 0.45, 0.58), target_world_m=(0.45, 2.0, 0.9))
    plan = ScanPlan(target_force_n=9.0, imaging="inline")
    _refused_before_moving(plan, sim_parts(phantom_dir, camera=away), SurfaceError, "sees .* points on the scan region")


def test_calibrations_of_another_robot_or_with_an_impossible_lag_are_refused() -> None:
    document = ProbeCalibration(robot="arm-2", probe="L7").to_json()
    with pytest.raises(CalibrationError, match="belongs to robot 'arm-2', not 'arm-1'"):
        parse_calibration(document, robot="arm-1")
    with pytest.raises(CalibrationError, match=r"lag_s=0.6 s is outside 0–0.5 s"):
        ProbeCalibration(robot="arm-1", probe="L7", lag_s=0.6)
    with pytest.raises(CalibrationError, match=r"spacing_lateral_mm=0\.0 mm"):
        ProbeCalibration(robot="arm-1", probe="L7", spacing_lateral_mm=0.0)


def test_force_presets_by_bmi() -> None:
    assert [force_for_bmi(b) for b in (17.0, 21.0, 27.0, 33.0)] == [7.0, 9.0, 11.0, 13.0]
    with pytest.raises(ScanPlanError, match="bmi=80"):
        force_for_bmi(80.0)
