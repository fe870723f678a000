"""What a fault run measures: the per-tick trace and the outcome (rules, latencies, the controlled stop)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.faults.base import Fault
from controller.faults.force import RigidObstacle
from controller.safety import SafetyMonitor, Verdict
from controller.types import FloatArray

if TYPE_CHECKING:
    from controller.faults.rig import FaultRig
    from controller.scan.job import ScanJob


@dataclass(frozen=True)
class FaultTrace:
    """Per tick from the injection to the end of the run. Forces [N]; ``witness_*`` from the simulator."""

    time_s: FloatArray  # (k,)
    phase: tuple[str, ...]
    contact_mode: tuple[str, ...]
    verdict: tuple[str, ...]  # the safety verdict of the tick: continue | warn | hold | stop
    progress: FloatArray  # (k,) 0..1 along the sweep
    target_force_n: FloatArray  # (k,) the procedure's commanded pressing force (0 while the contact model is free)
    force_n: FloatArray  # (k,) the pressing force the job read (as corrupted by a sensor fault)
    witness_pressing_n: FloatArray  # (k,) the simulated world's push on the probe along its axis
    witness_force_n: FloatArray  # (k,) |f| of the simulated world's force on the probe
    patient_force_n: FloatArray  # (k,) the skin's push on the probe along its axis: how hard the patient is pressed
    p_world_m: FloatArray  # (k, 3) probe tip
    axis_world: FloatArray  # (k, 3) probe axis (into the patient)


@dataclass(frozen=True)
class FaultOutcome:
    fault: str
    category: str
    description: str
    dt_s: float
    injected_s: float
    onset_s: float | None  # see the module docstring
    hold_s: float | None  # first HOLD verdict after the injection
    stop_s: float | None  # the STOP verdict (the tick whose check latched the monitor)
    stop_rule: str | None
    stop_detail: str
    stop_direction_world: tuple[float, float, float] | None
    first_touch_s: float | None  # obstacle: the first contact between probe and box
    imaging_error: str | None  # why the job's imaging pipeline stopped answering, if it did
    violation_rule: str | None  # force faults: the rule the simulated world broke first
    events: tuple[dict[str, Any], ...]  # the job's safety events from the injection on
    transitions: tuple[tuple[float, str, str, str], ...]  # (time, from, to, reason) from the injection on
    final_phase: str
    abort_reason: str | None
    latched_at_end: bool
    phase_after_acknowledge: str | None
    released_by_acknowledge: bool | None
    trace: FaultTrace
    wall_s: float
    details: dict[str, float] = field(default_factory=dict)

    @property
    def stop_latency_s(self) -> float | None:
        if self.stop_s is None or self.onset_s is None:
            return None
        return self.stop_s - self.onset_s

    @property
    def stop_latency_ticks(self) -> int | None:
        latency = self.stop_latency_s
        return None if latency is None else round(latency / self.dt_s)

    @property
    def hold_latency_s(self) -> float | None:
        if self.hold_s is None or self.onset_s is None:
            return None
        return self.hold_s - self.onset_s

    def row(self) -> dict[str, Any]:
        """The docs table's row: fault, rule, latency in ticks and ms (JSON-friendly)."""
        latency = self.stop_latency_s
        hold = self.hold_latency_s
        return {
            "fault": self.fault,
            "description": self.description,
            "rule": self.stop_rule,
            "latency_ticks": self.stop_latency_ticks,
            "latency_ms": None if latency is None else round(1e3 * latency, 1),
            "hold_latency_ms": None if hold is None else round(1e3 * hold, 1),
            "final_phase": self.final_phase,
            "world_broke": self.violation_rule,
            **{k: round(v, 4) for k, v in self.details.items()},
        }


class Recorder:
    """Collects the trace and the measurements tick by tick.

    For force faults a shadow ``SafetyMonitor`` (the job's limits, sensor and watchdog rules off) checks the
    simulated world's own wrench and the true pose every tick: its first STOP is when the world broke a limit."""

    def __init__(self, rig: FaultRig, job: ScanJob, fault: Fault) -> None:
        self.rig, self.job, self.fault = rig, job, fault
        self.columns: dict[str, list[Any]] = {name: [] for name in _TRACE_FIELDS}
        self.hold_s: float | None = None
        self.stop_s: float | None = None
        self.violation_s: float | None = None
        self.violation_rule: str | None = None
        self.first_failure_s: float | None = None
        self.first_touch_s: float | None = None
        self._failures = job.record.qp_failures
        cfg = job.safety_config
        self._shadow = SafetyMonitor(
            replace(cfg, sensor=replace(cfg.sensor, enabled=False), watchdog=replace(cfg.watchdog, enabled=False)),
            sensor_period_s=job.monitor.sensor_period_s,
        )
        self._shadow.start(rig.robot.time_s, job.monitor.phase)

    def tick(self, obs_time_s: float, tick: Any) -> None:
        job, fault = self.job, self.fault
        robot = self.rig.robot
        truth = robot.true_observation
        assert truth is not None
        status = job.procedure.status
        verdict = self._verdict()
        if verdict is Verdict.HOLD and self.hold_s is None:
            self.hold_s = obs_time_s
        if verdict is Verdict.STOP and self.stop_s is None:
            self.stop_s = obs_time_s
        witness = robot.witness_wrench_world
        if fault.category == "force" and self.violation_s is None:
            self._shadow.set_phase(job.monitor.phase, obs_time_s)
            world = replace(truth, wrench_world=witness.copy())
            decision = self._shadow.check(world)
            if decision.stop is not None:
                self.violation_s, self.violation_rule = obs_time_s, decision.stop.reason.value
        if job.record.qp_failures > self._failures and self.first_failure_s is None:
            self.first_failure_s = obs_time_s
        if isinstance(fault, RigidObstacle) and self.first_touch_s is None and fault.touching(self.rig):
            self.first_touch_s = obs_time_s + job.dt_s  # this tick's step touched; the next tick reads it
        axis = truth.R_world_probe[:, 2]
        row = {
            "time_s": obs_time_s,
            "phase": status.phase.value,
            "contact_mode": status.contact_mode,
            "verdict": verdict.name.lower(),
            "progress": status.progress,
            "target_force_n": tick.target_force_n if tick.target_force_n is not None else 0.0,
            "force_n": tick.force_n if tick.force_n is not None else math.nan,
            "witness_pressing_n": float(-axis @ witness[:3]),
            "witness_force_n": float(np.linalg.norm(witness[:3])),
            "patient_force_n": float(-axis @ robot.witness_skin_force_world_n),
            "p_world_m": truth.p_world_probe_m.copy(),
            "axis_world": axis.copy(),
        }
        for name, value in row.items():
            self.columns[name].append(value)

    def _verdict(self) -> Verdict:
        # The job's own verdict: a lasting hold or warning is reported once a second, but it holds every tick.
        return Verdict.STOP if self.job.monitor.latched else self.job.verdict

    def trace(self) -> FaultTrace:
        c = self.columns
        arrays = {
            name: np.asarray(values, dtype=float).reshape(-1, 3) if name in ("p_world_m", "axis_world")
            else np.asarray(values, dtype=float)
            for name, values in c.items()
            if name not in ("phase", "contact_mode", "verdict")
        }  # fmt: skip
        return FaultTrace(phase=tuple(c["phase"]), contact_mode=tuple(c["contact_mode"]), verdict=tuple(c["verdict"]),
                          **arrays)  # fmt: skip


_TRACE_FIELDS = tuple(f.name for f in fields(FaultTrace))
