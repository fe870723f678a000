"""The scan as the worker runs it: parameters → plan and parts, frames recorded during the sweep, the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.errors import ConfigError
from controller.scan.recording import RecordedScan
from controller.scan.report import ScanReport
from controller.worker.jobs import make_job
from controller.worker.rig import RobotNotScanReady, scan_job


def test_worker_parameters_become_a_plan_and_bad_ones_are_named(phantom_dir: Path) -> None:
    job = make_job("scan", {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "speed_mm_s": 6.0, "scan_id": 3})
    assert isinstance(job, RecordedScan) and job.plan.speed_mm_s == 6.0
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['colour'\]"):
        make_job("scan", {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "colour": "red"})
    with pytest.raises(ConfigError, match="missing parameter target_force_n"):
        make_job("scan", {"phantom_dir": str(phantom_dir)})
    with pytest.raises(ConfigError, match="bind_artifacts"):
        scan_job({"phantom_dir": str(phantom_dir), "target_force_n": 9.0}).start()
    with pytest.raises(ConfigError, match="no phantom on its table"):
        scan_job({"target_force_n": 9.0}).make_parts()


def test_a_scan_on_a_robot_kind_the_job_does_not_drive_is_refused_not_simulated(phantom_dir: Path) -> None:
    """The worst bug a clinical record can have: a plausible result that never happened. A scan started on an xArm
    must never run (and end done) on the simulation."""
    params = {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "robot": {"kind": "xarm", "address": "10.0.0.5"}}
    with pytest.raises(RobotNotScanReady, match="'xarm' is not yet driven end to end"):
        make_job("scan", params)


def test_a_short_recorded_scan_leaves_frames_and_a_report(phantom_dir: Path, tmp_path: Path) -> None:
    from models.reconstruction import FramesReader

    job = scan_job(
        {
            "phantom_dir": str(phantom_dir),
            "target_force_n": 9.0,
            "imaging": "inline",
            "sweep_limit_mm": 25.0,
            "world": {"rendering": "inline", "technician": {"start_level": "L3"}},
            "robot": {"kind": "sim", "name": "sim-table"},
        }
    )
    job.bind_artifacts(tmp_path)
    job.start()
    while not job.done:
        job.step()
    report = job.result()
    json.dumps(report, allow_nan=False)  # strict JSON: the backend stores it as is
    typed = ScanReport.model_validate(report)  # and it is the typed report
    assert typed.schema_ == "sonospine.report/1" and typed.state == "done"
    assert typed.frames > 50
    assert typed.robot == {"kind": "sim", "name": "sim-table", "address": None}
    assert typed.region is not None and typed.region.start_level == "L3"
    assert typed.sensing is not None and typed.sensing.camera == "sim-d435" and typed.sensing.surface_fit_rms_mm < 2
    frames = FramesReader(tmp_path / "frames")
    assert frames.header.complete and len(frames.tracking().time_s) == typed.frames
    assert (tmp_path / "force.png").stat().st_size > 0
    # A 25 mm sweep is too short to measure curves: the report says so instead of failing the scan.
    assert typed.imaging is not None
    assert typed.curves or typed.imaging.error or any("too few" in note for note in typed.imaging.notes)
