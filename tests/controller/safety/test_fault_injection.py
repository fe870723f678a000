"""Fault injection into the running simulated scan (issue 8): each fault is injected half a second into the sweep
and the test asserts the rule that fires, its latency from the fault's onset, and the controlled stop: the
commanded force ramps down, the probe never goes deeper, it lifts off along its axis, the arm retracts, the scan
ends ``aborted`` with the reason, and the monitor stays latched until a person acknowledges it.

One scan (inline imaging, 20 mm sweep) is run to its sweep once per module; each test plays its fault in a forked
copy of that process (``controller.faults.ScanCheckpoint``), so every fault meets the same scan state.
``pytest tests/controller/safety/test_fault_injection.py -s`` prints the latency table of docs/safety.md.
The killed worker is the backend's case:
tests/backend/test_supervision.py::test_killed_worker_aborts_the_scan_and_keeps_its_frames.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ProtectionDisabled
from controller.faults import (
    BackendSilence,
    DetectorDeath,
    FaultOutcome,
    FrozenSensor,
    NanSensor,
    RampingPush,
    RigidObstacle,
    RunawayForce,
    SaturatedSensor,
    ScanCheckpoint,
    UnsolvableQp,
)
from controller.safety import SafetyConfig
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from controller.scan.procedure import ProcedureConfig
from tests.controller.sim_parts import sim_parts

TARGET_FORCE_N = 10.0
DT_S = 1e-3  # the simulated robot's control period
RESTARTING_PHASES = {"home", "approach", "contact", "sweep"}
PROCEDURE = ProcedureConfig()
SAFETY = SafetyConfig()


@pytest.fixture(scope="module")
def plan() -> ScanPlan:
    return ScanPlan(target_force_n=TARGET_FORCE_N, sweep_limit_mm=20.0, imaging="inline")


@pytest.fixture(scope="module")
def table() -> Iterator[list[FaultOutcome]]:
    outcomes: list[FaultOutcome] = []
    yield outcomes
    if outcomes:
        print("\n| fault injected | rule that fires | latency (ticks) | latency (ms) | notes |")
        print("|---|---|---|---|---|")
        for o in outcomes:
            row = o.row()
            notes = ", ".join(f"{k} {v}" for k, v in row.items() if k not in _TABLE_KEYS and v is not None)
            print(f"| {o.description} | {o.stop_rule} | {row['latency_ticks']} | {row['latency_ms']} | {notes} |")


_TABLE_KEYS = {"fault", "description", "rule", "latency_ticks", "latency_ms", "final_phase"}


@pytest.fixture(scope="module")
def checkpoint(plan: ScanPlan, still_phantom_dir: Path) -> Iterator[ScanCheckpoint]:
    # A still patient: the stops' mechanics (a held force, no drop) are measured against a back that does not
    # breathe; the breathing patient's scan is tests/controller/scan/test_breathing_scan.py.
    sweeping = ScanCheckpoint(plan, lambda: sim_parts(still_phantom_dir), settle_s=0.5)
    sweeping.start()
    yield sweeping
    sweeping.close()


# --- the reaction every stop must show ---------------------------------------------------------------------------


def _index(outcome: FaultOutcome, time_s: float) -> int:
    return int(np.argmin(np.abs(outcome.trace.time_s - time_s)))


def assert_controlled_stop(outcome: FaultOutcome, *, reason_mentions: str, force_loop: bool = True) -> None:
    """Stop → lift-off → retract → aborted with the reason; latched and never restarted; no drop; lift along the
    probe axis; the commanded force ramps down. With ``force_loop=False`` (no usable force feedback or no QP while
    pressing) the QP fails every tick of the ramp and the hold policy keeps the last force until the contact is
    released: check that it is kept."""
    tr = outcome.trace
    assert outcome.stop_s is not None, f"{outcome.fault}: no STOP verdict ({outcome.events})"
    targets = [target for _, _, target, _ in outcome.transitions]
    assert targets == ["lift_off", "retract", "aborted"], outcome.transitions
    assert outcome.transitions[0][3].startswith("stop:") and reason_mentions in outcome.transitions[0][3]
    assert outcome.final_phase == "aborted" and outcome.abort_reason and reason_mentions in outcome.abort_reason

    k_stop = _index(outcome, outcome.stop_s)
    after = slice(k_stop, None)
    # Latched from the stop to the end, nothing restarts; acknowledging releases the latch and restarts nothing.
    assert set(tr.verdict[after]) == {"stop"}
    assert not RESTARTING_PHASES & set(tr.phase[k_stop + 1 :])
    assert outcome.latched_at_end and outcome.released_by_acknowledge and outcome.phase_after_acknowledge == "aborted"

    # The commanded pressing force ramps down (never up) while the probe is still pressing.
    pressing = [k for k in range(k_stop, len(tr.time_s)) if tr.contact_mode[k] == "normal"]
    commanded = tr.target_force_n[pressing]
    assert np.all(np.diff(commanded) <= 1e-9), "the commanded force rose after the stop"
    assert commanded[-1] <= PROCEDURE.lift_force_n + 0.05
    if not force_loop:  # the hold policy's force: kept (no drop) until the contact model lets go
        held = tr.patient_force_n[pressing]
        assert np.abs(held - tr.patient_force_n[k_stop]).max() < 0.5

    # Never a drop: the probe goes no deeper than it was when it stopped or when it pressed before the fault (a
    # probe pushed off the skin may come back to it), the patient is pressed no harder, and it ends off the skin.
    axis = tr.axis_world[k_stop]
    depth_mm = 1e3 * (tr.p_world_m - tr.p_world_m[k_stop]) @ axis
    deepest_mm = depth_mm[after].max() - max(depth_mm[k_stop], depth_mm[0])
    assert deepest_mm <= 0.5, f"the probe went {deepest_mm:.2f} mm deeper after the stop"
    patient = tr.patient_force_n
    assert patient[after].max() <= max(patient[k_stop], TARGET_FORCE_N) + 0.5
    assert abs(patient[-1]) < 0.05

    # Lift-off along the probe axis: from where the contact is released to the start of the retract.
    assert outcome.stop_direction_world is not None
    assert np.dot(outcome.stop_direction_world, -axis) > 0.999
    free = next(k for k in range(k_stop, len(tr.time_s)) if tr.contact_mode[k] == "free")
    retract = tr.phase.index("retract")
    lift = tr.p_world_m[retract] - tr.p_world_m[free]
    assert np.linalg.norm(lift) >= 0.9 * PROCEDURE.lift_height_m
    angle_deg = math.degrees(math.acos(float(np.clip(lift @ -axis / np.linalg.norm(lift), -1.0, 1.0))))
    assert angle_deg < 5.0, f"the lift-off left the probe axis by {angle_deg:.1f}°"


def stop_events(outcome: FaultOutcome) -> list[str]:
    return [e["rule"] for e in outcome.events if e["verdict"] == "stop"]


def record(table: list[FaultOutcome], outcome: FaultOutcome) -> FaultOutcome:
    table.append(outcome)
    return outcome


# --- force faults ------------------------------------------------------------------------------------------------


def test_rigid_obstacle_under_the_probe_stops_in_the_tick_of_the_spike(
    checkpoint: ScanCheckpoint, table: list[FaultOutcome]
) -> None:
    o = record(table, checkpoint.run(RigidObstacle()))
    assert o.stop_rule == "force" and {"force", "force_rate"} <= set(stop_events(o))
    assert o.details["force_at_stop_n"] > SAFETY.force.stop_n  # a real spike, not a threshold graze
    assert o.onset_s is not None and o.violation_rule == "force"
    assert o.stop_latency_ticks is not None and o.stop_latency_ticks <= 2
    assert o.first_touch_s is not None and o.stop_s is not None and o.stop_s - o.first_touch_s <= 2 * DT_S + 1e-9
    assert_controlled_stop(o, reason_mentions="force")


def test_ramping_push_on_the_probe_is_yielded_to_and_stopped_by_the_speed_limit(
    checkpoint: ScanCheckpoint, table: list[FaultOutcome]
) -> None:
    """Pushed back along its axis, the force-controlled probe yields: the measured force stays far inside the
    envelope and the stop comes from the near-patient speed limit as the push carries the probe away."""
    o = record(table, checkpoint.run(RampingPush(rate_n_s=40.0, direction="out")))
    assert o.stop_rule == "probe_speed" and o.violation_rule == "probe_speed"
    assert o.details["force_at_stop_n"] < SAFETY.force.warn_n
    assert o.stop_latency_ticks is not None and o.stop_latency_ticks <= 2
    assert_controlled_stop(o, reason_mentions="probe_speed")


def test_runaway_force_reference_warns_at_18_n_and_stops_at_25_n(
    checkpoint: ScanCheckpoint, table: list[FaultOutcome]
) -> None:
    o = record(table, checkpoint.run(RunawayForce(rate_n_s=20.0)))
    force_events = [e for e in o.events if e["rule"] == "force"]
    assert [e["verdict"] for e in force_events][:2] == ["warn", "stop"]
    warn, stop = force_events[0], force_events[1]
    assert SAFETY.force.warn_n <= warn["value"] < SAFETY.force.warn_n + 0.1
    assert SAFETY.force.stop_n <= stop["value"] < SAFETY.force.stop_n + 0.1
    assert o.stop_rule == "force" and o.violation_rule == "force"
    assert o.stop_latency_ticks is not None and o.stop_latency_ticks <= 2
    assert_controlled_stop(o, reason_mentions="force")


# --- sensor faults -----------------------------------------------------------------------------------------------


def test_frozen_sensor_stream_stops_on_the_third_tick_without_a_sample(
    checkpoint: ScanCheckpoint, table: list[FaultOutcome]
) -> None:
    o = record(table, checkpoint.run(FrozenSensor()))
    assert o.stop_rule == "sensor_stale"
    # the sim's sensor samples every tick: onset tick, +1, +2 are three sample periods without a sample
    assert o.stop_latency_ticks == SAFETY.sensor.stale_periods - 1
    assert o.stop_latency_ticks <= 2
    assert_controlled_stop(o, reason_mentions="sensor_stale")


def test_nan_sensor_stream_stops_in_the_same_tick(checkpoint: ScanCheckpoint, table: list[FaultOutcome]) -> None:
    o = record(table, checkpoint.run(NanSensor()))
    assert o.stop_rule == "sensor_nonfinite" and o.stop_latency_ticks == 0
    assert_controlled_stop(o, reason_mentions="sensor_nonfinite", force_loop=False)


def test_saturating_sensor_stops_in_the_same_tick(checkpoint: ScanCheckpoint, table: list[FaultOutcome]) -> None:
    o = record(table, checkpoint.run(SaturatedSensor()))
    assert o.stop_rule == "sensor_saturated" and o.stop_latency_ticks == 0
    assert {"sensor_saturated", "force"} <= set(stop_events(o))
    assert_controlled_stop(o, reason_mentions="sensor_saturated")


# --- watchdogs ---------------------------------------------------------------------------------------------------


def test_backend_silence_stops_within_200_ms(checkpoint: ScanCheckpoint, table: list[FaultOutcome]) -> None:
    o = record(table, checkpoint.run(BackendSilence()))
    assert o.stop_rule == "heartbeat"
    latency = o.stop_latency_s
    assert latency is not None
    limit = SAFETY.watchdog.heartbeat_timeout_s
    assert limit - 1.5 * DT_S <= latency <= limit + 1e-9  # stops on the first tick past 200 ms since the last beat
    assert o.details["from_last_heartbeat_ms"] <= 1e3 * (limit + DT_S) + 1e-6
    assert_controlled_stop(o, reason_mentions="heartbeat")


def test_dead_detector_holds_the_sweep_then_stops(checkpoint: ScanCheckpoint, table: list[FaultOutcome]) -> None:
    o = record(table, checkpoint.run(DetectorDeath()))
    assert o.imaging_error is not None and "died" in o.imaging_error  # seen as silence; the job did not crash
    assert o.stop_rule == "detector"
    hold, stop = o.hold_latency_s, o.stop_latency_s
    assert hold is not None and stop is not None
    w = SAFETY.watchdog
    # Each on the first tick past its limit (float clock: within a microsecond below, a tick above).
    assert w.detector_hold_after_s - 1e-6 <= hold <= w.detector_hold_after_s + 1.5 * DT_S
    assert w.detector_stop_after_s - 1e-6 <= stop <= w.detector_stop_after_s + 1.5 * DT_S
    # While held the sweep does not advance and the probe keeps pressing at the target force.
    tr = o.trace
    assert o.hold_s is not None and o.stop_s is not None
    held = slice(_index(o, o.hold_s), _index(o, o.stop_s))
    assert set(tr.verdict[held]) == {"hold"}
    assert np.ptp(tr.progress[held]) == 0.0
    assert np.abs(tr.patient_force_n[held] - TARGET_FORCE_N).max() < 0.5
    assert_controlled_stop(o, reason_mentions="detector")


def test_unsolvable_qp_holds_then_stops_after_n_failed_ticks(
    checkpoint: ScanCheckpoint, table: list[FaultOutcome]
) -> None:
    o = record(table, checkpoint.run(UnsolvableQp()))
    n = SAFETY.watchdog.qp_fail_stop_ticks
    assert o.stop_rule == "qp_failure"
    assert o.stop_latency_ticks == n - 1  # the n-th consecutive failed solve latches the stop in its own tick
    assert o.hold_latency_s is not None and o.hold_latency_s <= DT_S + 1e-9
    tr = o.trace
    assert o.hold_s is not None and o.stop_s is not None
    held = slice(_index(o, o.hold_s), _index(o, o.stop_s))
    assert set(tr.verdict[held]) == {"hold"} and np.ptp(tr.progress[held]) == 0.0
    assert np.abs(tr.patient_force_n[held] - TARGET_FORCE_N).max() < 0.5  # holding keeps pressing: no drop
    assert_controlled_stop(o, reason_mentions="QP failed", force_loop=False)


# --- no scan with a protection switched off ----------------------------------------------------------------------

_DISABLED = {
    "force": lambda c: dataclasses.replace(c, force=dataclasses.replace(c.force, enabled=False)),
    "force.rate": lambda c: dataclasses.replace(c, force=dataclasses.replace(c.force, rate_enabled=False)),
    "torque": lambda c: dataclasses.replace(c, torque=dataclasses.replace(c.torque, enabled=False)),
    "sensor": lambda c: dataclasses.replace(c, sensor=dataclasses.replace(c.sensor, enabled=False)),
    "sensor.zero_check_required": lambda c: dataclasses.replace(
        c, sensor=dataclasses.replace(c.sensor, zero_check_required=False)
    ),
    "motion": lambda c: dataclasses.replace(c, motion=dataclasses.replace(c.motion, enabled=False)),
    "motion.joint_limits_rad": lambda c: dataclasses.replace(
        c, motion=dataclasses.replace(c.motion, joint_limits_rad=())
    ),
    "watchdog": lambda c: dataclasses.replace(c, watchdog=dataclasses.replace(c.watchdog, enabled=False)),
}


@pytest.fixture(scope="module")
def prepared(plan: ScanPlan, still_phantom_dir: Path) -> Iterator[ScanJob]:
    job = ScanJob.prepared(plan, sim_parts(still_phantom_dir))
    yield job
    job.robot.disconnect()


def test_the_scan_job_runs_with_every_protection_on(prepared: ScanJob) -> None:
    assert prepared.safety_config.disabled_protections() == []


@pytest.mark.parametrize("protection", sorted(_DISABLED))
def test_the_scan_job_refuses_to_start_with_a_protection_disabled(prepared: ScanJob, protection: str) -> None:
    """Whatever safety configuration the job is given, it is validated before anything starts."""
    off: SafetyConfig = _DISABLED[protection](prepared.geometry.safety)
    geometry = dataclasses.replace(prepared.geometry, safety=off)
    with pytest.raises(ProtectionDisabled, match=protection.replace(".", r"\.")):
        ScanJob(prepared.plan, prepared.parts, geometry)
