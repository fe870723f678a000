"""Short scans of the simulated patient, end to end: the state machine, the force, the frames, a controlled stop,
and the tracked frames streamed to 3D Slicer while it runs."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.interop.igtl import IgtlReceiver, Received
from controller.interop.slicer_stream import SlicerStream, SlicerStreamConfig, open_slicer_stream
from controller.job import JobTick
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from controller.scan.recording import stored_geometry
from tests.controller.sim_parts import ScanRun, run_scan, sim_parts

WAIT_S = 30.0


def _run(
    phantom_dir: Path,
    stop_after_sweep_s: float | None = None,
    length_mm: float = 25.0,
    tracked_frames: SlicerStream | None = None,
) -> ScanRun:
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

    parts = replace(sim_parts(phantom_dir), tracked_frames=tracked_frames)
    return run_scan(plan, parts, on_tick=stop_button)


def _wait(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {WAIT_S} s"
        time.sleep(0.02)


@dataclass
class Slicer:
    """3D Slicer's side of the stream: an OpenIGTLink client decoding with pyigtl's codec, keeping every message."""

    stream: SlicerStream
    client: IgtlReceiver
    received: list[Received] = field(default_factory=list)

    def messages(self, device: str) -> list[Received]:
        self.received.extend(self.client.drain())
        return [r for r in self.received if r.device_name == device]


@pytest.fixture(scope="module")
def slicer() -> Iterator[Slicer]:
    stream = open_slicer_stream(SlicerStreamConfig(enabled=True, port=0))
    assert stream is not None
    client = IgtlReceiver("127.0.0.1", stream.port, queue_size=100_000)
    client.start()
    try:
        _wait(lambda: stream.clients == 1, "Slicer connected")
        yield Slicer(stream, client)
    finally:
        client.close()
        stream.close()


@pytest.fixture(scope="module")
def completed(phantom_dir: Path, slicer: Slicer) -> ScanRun:
    """A short scan with the robot's Slicer stream switched on, as a lab would watch it."""
    return _run(phantom_dir, tracked_frames=slicer.stream)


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


def _streamed(completed: ScanRun, slicer: Slicer) -> tuple[list[Any], list[Received], list[Received]]:
    frames = [t.frame for t in completed.ticks if t.frame is not None]
    _wait(lambda: len(slicer.messages("Image_Reference")) >= len(frames), f"{len(frames)} frames in Slicer")
    return frames, slicer.messages("Image_Reference"), slicer.messages("ProbeToReference")


def test_slicer_gets_every_recorded_frame_with_its_pixels_poses_and_timestamp(
    completed: ScanRun, slicer: Slicer
) -> None:
    frames, images, probes = _streamed(completed, slicer)
    assert slicer.stream.dropped == 0 and len(images) == len(probes) == len(frames) > 20
    stamps = np.array([r.timestamp_s for r in images])
    # the frames' own times (their image stamps less the image lag), on one clock in seconds since 1970
    np.testing.assert_allclose(np.diff(stamps), np.diff([f.time_s for f in frames]), atol=1e-5)
    assert abs(stamps[-1] - time.time()) < 3600.0
    np.testing.assert_allclose([r.timestamp_s for r in probes], stamps, atol=1e-6)
    geometry = stored_geometry()
    for image, probe, frame in zip(images, probes, frames, strict=True):
        np.testing.assert_array_equal(np.asarray(image.message.image)[0], frame.image)  # type: ignore[union-attr]
        T_ref_probe_mm = np.asarray(probe.message.matrix)  # type: ignore[union-attr]
        np.testing.assert_allclose(T_ref_probe_mm[:3, :3], frame.T_world_probe[:3, :3], atol=1e-5)
        np.testing.assert_allclose(T_ref_probe_mm[:3, 3], 1e3 * frame.T_world_probe[:3, 3], atol=1e-3)
        # a pixel lands in the reference where the scan's own reconstruction puts it (the stored-frame geometry)
        ijk_to_ref = np.asarray(image.message.ijk_to_world_matrix)  # type: ignore[union-attr]
        row, col = 87.0, 23.0
        expected_mm = 1e3 * (frame.T_world_probe @ np.append(geometry.pixel_to_probe_m(row, col), 1.0))[:3]
        np.testing.assert_allclose((ijk_to_ref @ [col, row, 0.0, 1.0])[:3], expected_mm, atol=1e-2)


def test_slicer_follows_the_scans_state(completed: ScanRun, slicer: Slicer) -> None:
    _wait(lambda: any(r.message.string == "done" for r in slicer.messages("ScanState")), "the final state")  # type: ignore[union-attr]
    states = [r.message.string for r in slicer.messages("ScanState")]  # type: ignore[union-attr]
    assert states == list(dict.fromkeys(t.state for t in completed.ticks))  # each once, in the scan's order
    assert states[-1] == "done" and "sweep" in states
