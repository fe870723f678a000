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

PARTIAL_SWEEP_MM = 70.0  # the planned sweep of the stopped scan
PARTIAL_STOP_Y_MM = 30.0  # where Stop is pressed (S's y; the sweep starts 15 mm before the start mark)
PARTIAL_SPEED_MM_S = 6.0  # a short test: twice the 3 mm/s default, the fastest sweep a plan allows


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


def _recorded(phantom_dir: Path, folder: Path, sweep_limit_mm: float, stop_at_y_mm: float | None) -> ScanReport:
    """A recorded scan of the simulated patient; with ``stop_at_y_mm``, Stop is pressed once the sweep gets there."""
    job = scan_job(
        {
            "phantom_dir": str(phantom_dir),
            "target_force_n": 9.0,
            "imaging": "inline",
            "sweep_limit_mm": sweep_limit_mm,
            "speed_mm_s": PARTIAL_SPEED_MM_S,
            "world": {"rendering": "inline", "technician": {"start_level": "L3"}},
        }
    )
    job.bind_artifacts(folder)
    job.start()
    while not job.done:
        job.step()
        reached = job.job.record.reached_y_mm
        if stop_at_y_mm is not None and reached >= stop_at_y_mm:
            job.request_stop("stop pressed")
            stop_at_y_mm = None
    return ScanReport.model_validate(job.result())


def test_a_scan_stopped_mid_sweep_is_measured_on_what_it_recorded_and_says_it_is_partial(
    phantom_dir: Path, tmp_path: Path
) -> None:
    report = _recorded(phantom_dir, tmp_path, sweep_limit_mm=PARTIAL_SWEEP_MM, stop_at_y_mm=PARTIAL_STOP_Y_MM)
    assert report.state == "aborted" and report.stop_reason == "stop pressed"
    c = report.completeness
    assert c is not None and c.planned_mm == pytest.approx(PARTIAL_SWEEP_MM)
    # the stop is asked at the reach; the sweep then ramps the force down while the reference creeps on
    start_y_mm = report.sweep.start_y_mm
    assert PARTIAL_STOP_Y_MM - start_y_mm <= c.swept_mm < PARTIAL_SWEEP_MM
    assert 0.0 < c.share < 1.0 and c.share == pytest.approx(c.swept_mm / c.planned_mm, abs=1e-3)
    assert c.levels_planned[-1] == "L3" and c.levels_swept and set(c.levels_swept) < set(c.levels_planned)
    assert c.levels_swept[-1] == "L3", "the sweep starts at the start mark: its level is reached first"
    assert c.status == "partial", c.reason
    assert c.reason is not None and "stop pressed" in c.reason and f"of {PARTIAL_SWEEP_MM:.0f} mm" in c.reason
    assert report.is_partial
    # measured on what was recorded: the coronal image and the curvature exist, levels were not counted
    assert report.coronal is not None and (tmp_path / report.coronal.file).stat().st_size > 0
    assert (tmp_path / "curvature.json").is_file()
    assert report.imaging is not None and report.imaging.error is None and not report.imaging.levels_identified
    assert report.coverage is not None and 0.0 < report.coverage.share <= 1.0
