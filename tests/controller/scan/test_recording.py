"""The scan as the worker runs it: parameters → plan, frames recorded during the sweep, the report at the end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.errors import ConfigError
from controller.scan.recording import RecordedScan
from controller.worker.jobs import make_job


def test_worker_parameters_become_a_plan_and_bad_ones_are_named(phantom_dir: Path) -> None:
    job = make_job("scan", {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "speed_mm_s": 10.0, "scan_id": 3})
    assert isinstance(job, RecordedScan) and job.plan.speed_mm_s == 10.0
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['colour'\]"):
        make_job("scan", {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "colour": "red"})
    with pytest.raises(ConfigError, match=r"missing parameter\(s\) \['phantom_dir'\]"):
        make_job("scan", {"target_force_n": 9.0})
    with pytest.raises(ConfigError, match="bind_artifacts"):
        RecordedScan.from_params({"phantom_dir": str(phantom_dir), "target_force_n": 9.0}).start()


def test_a_short_recorded_scan_leaves_frames_and_a_report(phantom_dir: Path, tmp_path: Path) -> None:
    from models.reconstruction import FramesReader

    job = RecordedScan.from_params(
        {
            "phantom_dir": str(phantom_dir),
            "target_force_n": 9.0,
            "imaging": "inline",
            "start_y_mm": 150.0,
            "end_y_mm": 175.0,
        }
    )
    job.bind_artifacts(tmp_path)
    job.start()
    while not job.done:
        job.step()
    report = job.result()
    json.dumps(report, allow_nan=False)  # strict JSON: the backend stores it as is
    assert report["schema"] == "sonospine.report/1" and report["state"] == "done"
    assert report["frames"] > 50
    frames = FramesReader(tmp_path / "frames")
    assert frames.header.complete and len(frames.tracking().time_s) == report["frames"]
    assert (tmp_path / "force.png").stat().st_size > 0
    # A 25 mm sweep is too short to measure curves: the report says so instead of failing the scan.
    assert report.get("curves") or report["imaging"].get("error")
