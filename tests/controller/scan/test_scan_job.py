"""Short scans of the simulated patient, end to end: the state machine, the force, the frames, a controlled stop."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from controller.job import JobTick
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from tests.controller.sim_parts import ScanRun, run_scan, sim_parts


def _run(phantom_dir: Path, stop_after_sweep_s: float | None = None, length_mm: float = 25.0) -> ScanRun:
    plan = ScanPlan(target_force_n=9.0, imaging="inline", sweep_limit_mm=length_mm)
    sweep_t0: list[float] = []
    pressed: list[bool] = []

    def stop_button(job: ScanJob, tick: JobTick) -> None:
        if tick.state == "sweep" and not sweep_t0:
            sweep_t0.append(tick.time_s)
        due = stop_after_sweep_s is not None and sweep_t0 and tick.time_s >= sweep_t0[0] + stop_after_sweep_s
        if due and not pressed:
            job.request_stop("stop pressed")
            pressed.append(True)

    return run_scan(plan, sim_parts(phantom_dir), on_tick=stop_button)


@pytest.fixture(scope="module")
def completed(phantom_dir: Path) -> ScanRun:
    return _run(phantom_dir)


def test_states_follow_the_procedure_and_every_transition_is_logged(completed: ScanRun) -> None:
    states = [t.state for t in completed.ticks]
    order = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert order == ["home", "approach", "contact", "sweep", "lift_off", "retract", "done"]
    transitions = completed.result["transitions"]
    assert [t["target"] for t in transitions if t["target"] != t["source"]] == order[1:]
    assert all(isinstance(t["time_s"], float) and t["reason"] for t in transitions)


def test_sweep_force_and_tracking_meet_the_scan_bounds(completed: ScanRun) -> None:
    force = completed.result["force"]
    assert force["max_abs_error_n"] < 1.0  # the paper's phantom figure
    assert force["rms_error_n"] < 0.3
    assert completed.result["tracking"]["lateral_rms_mm"] <= 2.0
    assert completed.result["qp_failures"] == 0
    assert not [e for e in completed.result["safety_events"] if e["verdict"] == "stop"]


def test_frames_are_published_with_pose_wrench_and_detection(completed: ScanRun) -> None:
    frames = [t.frame for t in completed.ticks if t.frame is not None]
    assert len(frames) > 20
    times = np.array([f.time_s for f in frames])
    assert np.allclose(np.diff(times), 0.1, atol=1.5e-3)  # 10 Hz
    frame = frames[-1]
    assert frame.image.shape == (120, 160) and frame.image.dtype == np.uint8
    assert frame.detection is not None and 0.0 <= frame.detection["confidence"] <= 1.0
    assert abs(-frame.T_world_probe[:3, 2] @ frame.wrench_world[:3] - 9.0) < 1.0


def test_the_tick_is_timed_by_section(completed: ScanRun) -> None:
    sections = completed.result["tick_sections_median_us"]
    assert set(sections) == {"read", "safety", "references", "control", "send", "imaging"}
    assert all(v > 0 for v in sections.values())


def test_stop_during_the_sweep_is_controlled_lift_off_then_retract(phantom_dir: Path) -> None:
    run = _run(phantom_dir, stop_after_sweep_s=2.0)
    assert run.result["state"] == "aborted" and run.result["stop_reason"] == "stop pressed"
    states = [t.state for t in run.ticks]
    order = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert order[-3:] == ["lift_off", "retract", "aborted"]
    lift = [t for t in run.ticks if t.state == "lift_off"]
    targets = np.array([t.target_force_n for t in lift if t.target_force_n > 0])
    assert np.all(np.diff(targets) <= 1e-9), "the force is ramped down, never stepped"
    forces = np.array([t.force_n for t in lift])
    assert np.abs(np.diff(forces)).max() < 0.5, "no drop: the measured force falls smoothly"
    z = np.array([t.T_world_probe[2, 3] for t in run.ticks if t.state in ("lift_off", "retract")])
    assert z[-1] > z[0] + 0.03, "the probe lifts off and retracts"


def test_lasting_warnings_are_reported_once_a_second_with_their_count(completed: ScanRun) -> None:
    events = completed.result["safety_events"]
    by_rule: dict[tuple[str, str], list[float]] = {}
    for e in events:
        by_rule.setdefault((e["rule"], e["verdict"]), []).append(e["time_s"])
        assert e["occurrences"] >= 1
    for (_, verdict), times in by_rule.items():
        if verdict != "stop":
            assert all(b - a >= 1.0 - 1e-9 for a, b in pairwise(times))
