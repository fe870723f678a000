"""Fault injection into a running simulated scan: the evidence that every safety rule reacts, and how fast.

Each fault enters at a boundary the scan already has, not by patching private state:

- the robot — ``FaultyRobot`` wraps the job's ``SimRobot`` (``Robot`` interface): its ``get_observation`` may
  corrupt the reading (frozen, NaN, saturated F/T), its ``send_action`` may push on the probe before the physics
  step, and it keeps the simulator's own account of the contact force (the witness, independent of the sensor);
- the simulated world — a rigid PyBullet box on the skin ahead of the probe;
- the backend link — ``ScanJob.set_link_alive(False)``;
- the imaging pipeline — ``DeadImaging`` wraps ``job.imaging`` and stops delivering results (a dead detector);
- the QP solver — ``ContradictoryForceBound`` wraps the controller's solver and hands it an empty force interval.

``run_fault(job, fault)`` injects one fault into a job that is sweeping, steps the job until it has stopped,
lifted off and retracted (or only until the STOP verdict), and returns a ``FaultOutcome``: the rules that fired,
the verdict's latency from the fault's onset, the procedure's transitions and a per-tick trace. ``ScanCheckpoint``
runs one scan to its sweep and plays each fault in a forked copy of that process, so every fault meets the same
scan state and the approach (~15 s of simulated time) is paid once. Used by
``tests/controller/safety/test_fault_injection.py`` and ``sonospine bench faults``.

Latency is measured on the simulated clock, from the fault's onset to the tick whose safety check answered STOP:
for sensor faults the first tick that delivered a bad reading; for force faults the first tick at which the
simulator's witness force broke a force stop limit (|f| ≥ ``force.stop_n`` or its rise over the rate window ≥
``force.max_rise_rate_n_s``); for backend silence the last heartbeat; for a dead detector the last delivered
detection; for the QP the first failed solve.
"""

from __future__ import annotations

import os
import pickle
import time
import traceback
from collections.abc import Callable
from typing import Any, Literal, TypeVar

import numpy as np

from controller.faults.base import Fault, FaultInjectionError
from controller.faults.force import RampingPush, RigidObstacle, RunawayForce
from controller.faults.record import FaultOutcome, Recorder
from controller.faults.rig import FaultRig, rig_parts
from controller.faults.watchdogs import BackendSilence, DetectorDeath
from controller.scan.job import ScanJob
from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan
from controller.scan.procedure import ScanPhase

RunUntil = Literal["stop", "ended"]
T = TypeVar("T")


def run_fault(
    rig: FaultRig,
    job: ScanJob,
    fault: Fault,
    *,
    until: RunUntil = "ended",
    after_stop_s: float = 0.05,
    max_run_s: float = 40.0,
    acknowledge_by: str | None = "fault-injection run",
) -> FaultOutcome:
    """Inject ``fault`` into ``job`` (started, sweeping, built from ``rig``'s parts) and step it: ``until="ended"``
    runs to the end of the scan (lift-off, retract, aborted), ``"stop"`` ``after_stop_s`` past the STOP verdict.
    ``max_run_s`` of simulated time bounds a run whose reaction never comes. At the end a latched monitor is
    acknowledged by ``acknowledge_by`` (None: left latched) to show that this releases the latch and restarts
    nothing."""
    if job.done or job.procedure.status.phase is not ScanPhase.SWEEP:
        raise FaultInjectionError(
            f"faults are injected into a sweeping scan; the job is in {job.procedure.status.phase.value}"
        )
    wall0 = time.perf_counter()
    events_before = len(job.safety_events)
    transitions_before = len(job.procedure.status.transitions)
    injected_s = rig.robot.time_s
    fault.inject(rig, job)
    recorder = Recorder(rig, job, fault)
    while not job.done:
        obs_time_s = rig.robot.time_s
        tick = job.step()
        recorder.tick(obs_time_s, tick)
        if recorder.stop_s is not None and until == "stop" and obs_time_s >= recorder.stop_s + after_stop_s:
            break
        if obs_time_s - injected_s > max_run_s:
            break
    onset = _onset(fault, recorder, injected_s)
    stop = job.monitor.stop_request
    latched = job.monitor.latched
    released: bool | None = None
    phase_after: str | None = None
    if acknowledge_by is not None and latched:
        job.monitor.acknowledge(acknowledge_by, rig.robot.time_s)
        released = not job.monitor.latched
        phase_after = job.procedure.status.phase.value
    status = job.procedure.status
    details: dict[str, float] = {}
    if isinstance(fault, RigidObstacle) and recorder.first_touch_s is not None and recorder.stop_s is not None:
        details["from_first_touch_ms"] = 1e3 * (recorder.stop_s - recorder.first_touch_s)
    if isinstance(fault, RampingPush | RunawayForce) and fault.onset_s is not None and recorder.stop_s is not None:
        details["from_ramp_start_ms"] = 1e3 * (recorder.stop_s - fault.onset_s)
    trace = recorder.columns
    if recorder.stop_s is not None:
        k = trace["time_s"].index(recorder.stop_s)
        details["force_at_stop_n"] = trace["witness_force_n"][k]
        patient = trace["patient_force_n"][k:]
        details["peak_patient_force_after_stop_n"] = max(patient)
        pressing = [i for i, mode in enumerate(trace["contact_mode"][k:]) if mode == "normal"]
        if pressing:  # how hard the patient was still pressed when the contact model let go
            details["force_at_release_n"] = patient[pressing[-1]]
    sweeping = [i for i, phase in enumerate(trace["phase"]) if phase == "sweep"]
    if sweeping and recorder.stop_s is None:  # not stopped: how far the probe went, against its reference
        p0, p1 = trace["p_world_m"][0], trace["p_world_m"][sweeping[-1]]
        details["sweep_travel_mm"] = 1e3 * float(np.linalg.norm(p1 - p0))
        progress = trace["progress"][sweeping[-1]] - trace["progress"][0]
        details["sweep_reference_travel_mm"] = progress * (job.sweep.end_y_mm - job.sweep.start_y_mm)
    if isinstance(fault, BackendSilence) and recorder.stop_s is not None:
        details["from_last_heartbeat_ms"] = 1e3 * (recorder.stop_s - (injected_s - job.dt_s))
    if not job.done:
        job.close()
    return FaultOutcome(
        fault=fault.name,
        category=fault.category,
        description=fault.description,
        dt_s=job.dt_s,
        injected_s=injected_s,
        onset_s=onset,
        hold_s=recorder.hold_s,
        stop_s=recorder.stop_s,
        stop_rule=None if stop is None else stop.reason.value,
        stop_detail="" if stop is None else stop.detail,
        stop_direction_world=None if stop is None else stop.retract_direction_world,
        first_touch_s=recorder.first_touch_s,
        violation_rule=recorder.violation_rule,
        imaging_error=job.imaging_error,
        events=tuple(job.safety_events[events_before:]),
        transitions=tuple((t.time_s, t.source, t.target, t.reason) for t in status.transitions[transitions_before:]),
        final_phase=status.phase.value,
        abort_reason=job.procedure.abort_reason,
        latched_at_end=latched,
        phase_after_acknowledge=phase_after,
        released_by_acknowledge=released,
        trace=recorder.trace(),
        wall_s=time.perf_counter() - wall0,
        details=details,
    )


def _onset(fault: Fault, recorder: Recorder, injected_s: float) -> float | None:
    if fault.category == "force":
        return recorder.violation_s
    if fault.category == "heartbeat":
        return injected_s  # the first tick without a heartbeat
    if isinstance(fault, DetectorDeath):
        return fault.silence_from_s()
    if fault.category == "qp":
        return recorder.first_failure_s
    return fault.onset_s


# --- one scan, many faults ------------------------------------------------------------------------------------------


def in_forked_copy(fn: Callable[[], T]) -> T:
    """Run ``fn`` in a forked copy of this process and return its (picklable) result; the parent is untouched.

    The child inherits everything, including the in-process PyBullet world; it exits without running the
    parent's clean-up. An exception in the child is raised here as ``FaultInjectionError`` with its traceback."""
    if not hasattr(os, "fork"):
        raise FaultInjectionError("forking a running scan needs os.fork (Linux, macOS)")
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - runs in the child
        os.close(read_fd)
        code = 0
        try:
            payload = pickle.dumps(("ok", fn()))
        except BaseException:
            payload, code = pickle.dumps(("error", traceback.format_exc())), 1
        with os.fdopen(write_fd, "wb") as pipe:
            pipe.write(payload)
        os._exit(code)
    os.close(write_fd)
    with os.fdopen(read_fd, "rb") as pipe:
        payload = pipe.read()
    _, status = os.waitpid(pid, 0)
    if not payload:
        raise FaultInjectionError(f"the forked scan died without an answer (wait status {status})")
    kind, value = pickle.loads(payload)
    if kind != "ok":
        raise FaultInjectionError(f"the forked scan failed:\n{value}")
    result: T = value
    return result


class ScanCheckpoint:
    """A scan run once to ``settle_s`` into its sweep; ``run(fault)`` plays a fault from there in a forked copy.

    ``make_parts`` builds the scan's parts (for the simulation: ``controller.world.parts.sim_scan_parts``); they are
    wrapped in a fault rig before the job is built. A forked copy must not share a child process's queues with its
    parent: the plan needs ``imaging="inline"`` and the parts an inline-rendering world. With ``fork=False`` every
    run starts its own scan from scratch (slower, for systems without fork)."""

    def __init__(
        self, plan: ScanPlan, make_parts: Callable[[], ScanParts], settle_s: float = 0.5, fork: bool = True
    ) -> None:
        if fork and plan.imaging != "inline":
            raise FaultInjectionError(f"a forked scan needs imaging='inline', got imaging={plan.imaging!r}")
        self.plan, self.make_parts, self.settle_s, self.fork = plan, make_parts, settle_s, fork
        self.sweeping: tuple[FaultRig, ScanJob] | None = None
        self.reach_wall_s = 0.0

    @property
    def job(self) -> ScanJob | None:
        return None if self.sweeping is None else self.sweeping[1]

    def _sweeping_job(self) -> tuple[FaultRig, ScanJob]:
        t0 = time.perf_counter()
        rig, parts = rig_parts(self.plan, self.make_parts())
        job = ScanJob.prepared(self.plan, parts)
        job.start()
        sweep_from: float | None = None
        while not job.done:
            phase = job.procedure.status.phase
            if phase is ScanPhase.SWEEP:
                sweep_from = rig.robot.time_s if sweep_from is None else sweep_from
                if rig.robot.time_s - sweep_from >= self.settle_s:
                    break
            elif phase.value in ("lift_off", "retract", "done", "aborted"):
                break
            job.step()
        if job.done or job.procedure.status.phase is not ScanPhase.SWEEP:
            reason = job.procedure.abort_reason
            job.close()
            raise FaultInjectionError(f"the scan did not reach its sweep (phase {job.procedure.status.phase.value}, "
                                      f"reason {reason!r})")  # fmt: skip
        self.reach_wall_s = time.perf_counter() - t0
        return rig, job

    def start(self) -> None:
        if self.fork and self.sweeping is None:
            self.sweeping = self._sweeping_job()

    def run(self, fault: Fault, **options: Any) -> FaultOutcome:
        if not self.fork:
            rig, job = self._sweeping_job()
            try:
                return run_fault(rig, job, fault, **options)
            finally:
                job.close()
        self.start()
        assert self.sweeping is not None
        rig, sweeping = self.sweeping
        return in_forked_copy(lambda: run_fault(rig, sweeping, fault, **options))

    def close(self) -> None:
        if self.sweeping is not None:
            self.sweeping[1].close()
            self.sweeping = None
