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

import abc
import math
import os
import pickle
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Literal, TypeVar, cast

import numpy as np

from controller.errors import ControllerError
from controller.qp.problem import QpProblem
from controller.qp.solution import QpSolution
from controller.qp.solvers import QpSolver
from controller.robots.base import Action, FloatArray, Observation, Robot
from controller.safety import Rule, SafetyMonitor, Verdict
from controller.scan.imaging import FrameRequest, FrameResult, ImagingError, ImagingPipeline
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from controller.scan.procedure import ScanPhase

# The FT300's measuring range (Robotiq FT 300 datasheet): ±300 N on each force axis, ±30 N·m on each moment axis.
FT300_RANGE_FORCE_N = 300.0
FT300_RANGE_TORQUE_NM = 30.0

FaultCategory = Literal["force", "sensor", "heartbeat", "detector", "qp"]
RunUntil = Literal["stop", "ended"]
T = TypeVar("T")


class FaultInjectionError(ControllerError):
    """A fault could not be injected (the job is not in a state the fault needs) or its branch failed."""


# --- the robot boundary ----------------------------------------------------------------------------------------


class FaultyRobot(Robot):
    """The job's ``SimRobot`` behind the ``Robot`` interface, with room for faults on both sides of the tick.

    ``true_observation`` is the uncorrupted reading of the current tick. ``witness_wrench_world`` is the wrench
    (6,) [N, N·m] the simulated world exerted on the probe during the last physics step, at the tip, world axes,
    summed from the simulator's own contact models (soft skin, rigid obstacles) and the applied pushes, not read
    from the F/T sensor; ``witness_skin_force_world_n`` (3,) [N] is the skin's part of it, the force on the patient.
    Anything else (``time_s``, ``contact_reading``, ``client_id``, ...) is the inner robot's.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.sensor_faults: list[SensorFault] = []
        self.pushes: list[RampingPush] = []
        self.obstacle_ids: list[int] = []
        self.true_observation: Observation | None = None
        self.witness_wrench_world = np.zeros(6)
        self.witness_skin_force_world_n = np.zeros(3)
        self._push_applied_n = np.zeros(3)

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return bool(self.inner.is_connected)

    def get_observation(self) -> Observation:
        obs: Observation = self.inner.get_observation()
        self.true_observation = obs
        self._witness(obs.p_world_probe_m)
        for fault in self.sensor_faults:
            obs = fault.corrupt(obs)
        return obs

    def send_action(self, action: Action) -> Action:
        applied = np.zeros(3)
        for push in self.pushes:
            applied += push.apply(self.inner, self.true_observation)
        self._push_applied_n = applied
        sent: Action = self.inner.send_action(action)
        return sent

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes this wrapper lacks: the simulator's extras stay reachable.
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _witness(self, p_tip_m: FloatArray) -> None:
        import pybullet as pb

        inner = self.inner
        wrench = np.zeros(6)
        wrench[:3] = self._push_applied_n  # applied at the tip: no moment about it
        skin = np.zeros(3)
        for reading in inner.soft_readings.values():
            skin += reading.force_world_n
            wrench[3:] += reading.moment_tip_world_nm
        wrench[:3] += skin
        for body in self.obstacle_ids:
            points = pb.getContactPoints(inner.robot_id, body, inner.probe_link, -1, physicsClientId=inner.client_id)
            for p in points:
                # On body A (the probe): the normal force along contactNormalOnB, friction along the reported axes.
                f = p[9] * np.asarray(p[7]) + p[10] * np.asarray(p[11]) + p[12] * np.asarray(p[13])
                wrench[:3] += f
                wrench[3:] += np.cross(np.asarray(p[5]) - p_tip_m, f)
        self.witness_wrench_world = wrench
        self.witness_skin_force_world_n = skin


def install(job: ScanJob) -> FaultyRobot:
    """Put the job's robot behind a ``FaultyRobot`` (once; a pass-through until a fault is injected)."""
    if not hasattr(job, "robot"):
        raise FaultInjectionError("the job has no robot yet; call job.start() before installing the fault wrapper")
    robot: Any = job.robot
    if isinstance(robot, FaultyRobot):
        return robot
    wrapper = FaultyRobot(robot)
    job.robot = cast(Any, wrapper)  # the job uses the Robot interface and ``time_s``, both of which it forwards
    return wrapper


# --- faults ------------------------------------------------------------------------------------------------------


class Fault(abc.ABC):
    """One fault. ``inject`` arms it on the running job; ``onset_s`` is set by the fault, or by the runner when the
    fault's effect is first seen (see the module docstring for each kind's onset)."""

    name: str
    description: str
    category: ClassVar[FaultCategory]
    stop_rules: ClassVar[tuple[Rule, ...]]  # the rules allowed to be the reason of the stop

    def __init__(self) -> None:
        self.onset_s: float | None = None

    @abc.abstractmethod
    def inject(self, job: ScanJob) -> None:
        """Arm the fault; it acts from the job's next tick on."""


class SensorFault(Fault):
    """A fault of the F/T stream: ``corrupt`` turns each true observation into what the job reads."""

    category: ClassVar[FaultCategory] = "sensor"

    def inject(self, job: ScanJob) -> None:
        install(job).sensor_faults.append(self)

    def corrupt(self, obs: Observation) -> Observation:
        if self.onset_s is None:
            self.onset_s = obs.time_s
        return self._corrupt(obs)

    @abc.abstractmethod
    def _corrupt(self, obs: Observation) -> Observation: ...


class FrozenSensor(SensorFault):
    """The F/T stream stops: from the onset the wrench and its sample counter never change again."""

    name = "frozen_sensor"
    stop_rules = (Rule.SENSOR_STALE,)
    description = "frozen F/T stream (wrench and wrench_seq stop changing)"

    def __init__(self) -> None:
        super().__init__()
        self._frozen: tuple[FloatArray, int] | None = None

    def inject(self, job: ScanJob) -> None:
        robot = install(job)
        last = robot.true_observation
        if last is not None:  # the last sample the job read stays the reading
            self._frozen = (last.wrench_world.copy(), last.wrench_seq)
        super().inject(job)

    def _corrupt(self, obs: Observation) -> Observation:
        if self._frozen is None:
            self._frozen = (obs.wrench_world.copy(), obs.wrench_seq - 1)
        wrench, seq = self._frozen
        return replace(obs, wrench_world=wrench.copy(), wrench_seq=seq)


class NanSensor(SensorFault):
    """The F/T stream keeps arriving but carries NaN on every axis (a broken cable, a parser fault)."""

    name = "nan_sensor"
    stop_rules = (Rule.SENSOR_NONFINITE,)
    description = "NaN F/T stream"

    def _corrupt(self, obs: Observation) -> Observation:
        return replace(obs, wrench_world=np.full(6, math.nan))


class SaturatedSensor(SensorFault):
    """The sensor reads its range limit along the probe axis (as a pressing force), the other axes as measured.

    ``range_force_n`` is the FT300's ±300 N; the monitor's saturation limit is 95 % of it."""

    name = "saturated_sensor"
    stop_rules = (Rule.SENSOR_SATURATED,)
    description = "saturating sensor (probe-axis force at the FT300's 300 N range limit)"

    def __init__(self, range_force_n: float = FT300_RANGE_FORCE_N) -> None:
        super().__init__()
        self.range_force_n = range_force_n

    def _corrupt(self, obs: Observation) -> Observation:
        R = obs.R_world_probe
        f_probe = R.T @ obs.wrench_world[:3]
        f_probe[2] = -self.range_force_n  # the surface pushes back along −z of the probe when the probe presses
        wrench = obs.wrench_world.copy()
        wrench[:3] = R @ f_probe
        return replace(obs, wrench_world=wrench)


PushDirection = Literal["out", "in", "lateral"]
_PUSH_WORDS = {
    "out": "along the probe axis, out of the patient",
    "in": "along the probe axis, into the patient",
    "lateral": "across the probe",
}


class RampingPush(Fault):
    """An external force on the probe at its tip, growing at ``rate_n_s`` from the onset.

    ``direction="out"``: along the probe axis, out of the patient (the patient pushing back against the probe); the
    F/T sensor sees it on top of the skin's reaction, the force loop yields to it, and the probe is pushed away.
    ``"lateral"``: across the probe (its x axis), which the impedance resists, so the measured force climbs through
    the envelope. ``"in"``: along the axis into the patient (someone pressing on the probe); a wrist F/T sensor sees
    the push *subtract* from the skin's reaction, so no rule can see it (kept to show that limit; see
    docs/safety.md). The push lasts until the safety layer stops the scan (the person lets go when the robot stops).
    """

    name = "ramping_push"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE, Rule.FORCE_RATE, Rule.PROBE_SPEED)
    description = "ramping push on the probe"

    def __init__(self, rate_n_s: float = 40.0, direction: PushDirection = "out") -> None:
        super().__init__()
        if not (math.isfinite(rate_n_s) and rate_n_s > 0):
            raise FaultInjectionError(f"rate_n_s={rate_n_s} must be a finite number > 0")
        if direction not in ("out", "in", "lateral"):
            raise FaultInjectionError(f"direction={direction!r} is not known; allowed: out, in, lateral")
        self.rate_n_s, self.direction = rate_n_s, direction
        self.name = f"ramping_push_{direction}"
        self.description = f"ramping push on the probe, {rate_n_s:g} N/s, {_PUSH_WORDS[direction]}"
        self._job: ScanJob | None = None

    def inject(self, job: ScanJob) -> None:
        self._job = job
        install(job).pushes.append(self)

    def apply(self, sim: Any, obs: Observation | None) -> FloatArray:
        """Apply this tick's push before the physics step (PyBullet clears external forces after each step)."""
        import pybullet as pb

        if obs is None or self._job is None:
            return np.zeros(3)
        if self.onset_s is None:
            self.onset_s = obs.time_s
        if self._job.monitor.latched:
            return np.zeros(3)
        magnitude = self.rate_n_s * (obs.time_s - self.onset_s)
        R = obs.R_world_probe
        direction = {"out": -R[:, 2], "in": R[:, 2], "lateral": R[:, 0]}[self.direction]
        force = magnitude * direction
        pb.applyExternalForce(
            sim.robot_id, sim.probe_link, force.tolist(), obs.p_world_probe_m.tolist(), pb.WORLD_FRAME,
            physicsClientId=sim.client_id,
        )  # fmt: skip
        return force


class RunawayReference:
    """The scan procedure behind a wrapper whose sweep force reference runs away at ``rate_n_s`` (a fault in the
    reference path: a wrong preset or gain schedule). The rest of the procedure is the real one."""

    def __init__(self, inner: Any, rate_n_s: float, from_s: float) -> None:
        self.inner, self.rate_n_s, self.from_s = inner, rate_n_s, from_s

    def step(self, obs: Observation, dt_s: float) -> Any:
        ref = self.inner.step(obs, dt_s)
        if self.inner.status.phase is ScanPhase.SWEEP:
            ref.force_n[0] = self.inner.target_force_n + self.rate_n_s * (obs.time_s - self.from_s)
        return ref

    def __getattr__(self, name: str) -> Any:
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


class RunawayForce(Fault):
    """The robot's own push ramps: the sweep's force reference climbs at ``rate_n_s`` (below the rate limit), so the
    force envelope must warn at 18 N and stop at 25 N. (The QP's force bound is also 25 N.)"""

    name = "runaway_force"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE,)
    description = "ramping push by the robot (force reference runs away)"

    def __init__(self, rate_n_s: float = 20.0) -> None:
        super().__init__()
        self.rate_n_s = rate_n_s
        self.description = f"ramping push by the robot: force reference runs away at {rate_n_s:g} N/s"

    def inject(self, job: ScanJob) -> None:
        self.onset_s = job.robot.time_s
        job.procedure = cast(Any, RunawayReference(job.procedure, self.rate_n_s, self.onset_s))


class RigidObstacle(Fault):
    """A rigid box across the sweep path: its near side ``gap_mm`` ahead of the probe's leading side (negative:
    under the face), its top ``height_mm`` above the probe face, which the press has sunk below the skin.

    The default is a rigid step under the leading 2 mm of the face, 0.2 mm proud of it, with a contact stiffness
    of 1e5 N/m (20 × the back's): the face lands on rigid material within one physics step, the force spike of the
    issue (measured: 10 → 70 N in one step). A box *ahead* of the probe (``gap_mm > 0``) does not make a spike at
    sweep speed: the compliant sweep impedance lets the probe stall against it (see docs/safety.md).
    ``stiffness_n_m=None`` uses PyBullet's constraint contact, whose push-out of the overlap is an impulse."""

    name = "rigid_obstacle"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE, Rule.FORCE_RATE, Rule.TORQUE_TILT, Rule.TORQUE_TWIST)
    description = "rigid obstacle under the probe (force spike)"

    def __init__(
        self,
        gap_mm: float = -2.0,
        height_mm: float = 0.2,
        depth_mm: float = 15.0,
        length_mm: float = 20.0,
        width_mm: float = 60.0,
        stiffness_n_m: float | None = 1.0e5,
    ) -> None:
        super().__init__()
        self.gap_mm, self.height_mm, self.depth_mm = gap_mm, height_mm, depth_mm
        self.length_mm, self.width_mm, self.stiffness_n_m = length_mm, width_mm, stiffness_n_m
        self.body_id: int | None = None
        self.first_touch_s: float | None = None
        if gap_mm > 0:
            self.description = f"rigid step {height_mm:g} mm high, {gap_mm:g} mm ahead of the probe"

    def inject(self, job: ScanJob) -> None:
        import pybullet as pb

        robot = install(job)
        sim = robot.inner
        obs = robot.true_observation or sim.get_observation()
        c = sim.client_id
        # How far the probe's collision box reaches ahead of the tip along the sweep direction (its support).
        shape = pb.getCollisionShapeData(sim.robot_id, sim.probe_link, physicsClientId=c)[0]
        half = 0.5 * np.asarray(shape[3])
        T_patient_probe = job.surface.to_patient(obs.T_world_probe)
        x_m, y_m = float(T_patient_probe[0, 3]), float(T_patient_probe[1, 3])
        ahead = job.surface.frame_at(x_m, y_m).cranial_world
        in_probe = obs.R_world_probe.T @ ahead
        reach_m = float(np.sum(half * np.abs(in_probe)))  # the box is centred on the probe axis
        length, width = self.length_mm / 1e3, self.width_mm / 1e3
        centre_y = y_m + reach_m + self.gap_mm / 1e3 + length / 2
        frame = job.surface.frame_at(x_m, centre_y)
        # Heights along the skin normal, from the probe face (the tip), which the press has sunk below the skin.
        under = job.surface.frame_at(x_m, y_m)
        face_level = float((obs.p_world_probe_m - under.p_world_m) @ under.normal_world)
        n = frame.normal_world
        top = face_level + self.height_mm / 1e3
        bottom = top - (self.height_mm + self.depth_mm) / 1e3
        centre = frame.p_world_m + 0.5 * (top + bottom) * n
        half_extents = [width / 2, length / 2, (top - bottom) / 2]
        quat = _quaternion_xyzw(frame.R_world_probe)
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=c)
        visual = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=(0.3, 0.3, 0.35, 1), physicsClientId=c
        )
        body = pb.createMultiBody(0.0, box, visual, centre.tolist(), quat, physicsClientId=c)
        if self.stiffness_n_m is not None:
            pb.changeDynamics(
                body, -1, contactStiffness=self.stiffness_n_m, contactDamping=0.01 * self.stiffness_n_m,
                physicsClientId=c,
            )  # fmt: skip
        self.body_id = body
        robot.obstacle_ids.append(body)
        self.onset_s = sim.time_s  # the box is there from the next tick's physics step on

    def touching(self, job: ScanJob) -> bool:
        import pybullet as pb

        sim = job.robot.inner if isinstance(job.robot, FaultyRobot) else job.robot
        if self.body_id is None or not sim.is_connected:
            return False
        return bool(pb.getContactPoints(sim.robot_id, self.body_id, sim.probe_link, -1, physicsClientId=sim.client_id))


class BackendSilence(Fault):
    """The backend stops sending heartbeats (``ScanJob.set_link_alive(False)``); the monitor must stop within
    ``watchdog.heartbeat_timeout_s`` (200 ms) of the last heartbeat."""

    name = "backend_silent"
    category: ClassVar[FaultCategory] = "heartbeat"
    stop_rules = (Rule.HEARTBEAT,)
    description = "backend silent (no heartbeat)"

    def inject(self, job: ScanJob) -> None:
        job.set_link_alive(False)


class DeadImaging:
    """An ``ImagingPipeline`` whose detector has died: nothing submitted is ever answered, and asking for a result
    raises ``ImagingError`` as ``ProcessImaging`` does when its process has gone. ``first_miss_s`` is the time
    (``clock()``) of the first result asked for and not delivered."""

    def __init__(self, inner: ImagingPipeline, died_at_s: float, clock: Callable[[], float]) -> None:
        self.inner, self.died_at_s, self.clock = inner, died_at_s, clock
        self.unanswered = 0
        self.first_miss_s: float | None = None

    def start(self) -> None:
        self.inner.start()

    def ready(self) -> bool:
        return self.inner.ready()  # it died after starting

    def submit(self, request: FrameRequest) -> None:
        self.unanswered += 1  # the request goes nowhere

    def result(self, seq: int, timeout_s: float = 30.0) -> FrameResult:
        if self.first_miss_s is None:
            self.first_miss_s = self.clock()
        raise ImagingError(f"the detector died at t = {self.died_at_s:.3f} s; frame {seq} was never answered")

    def close(self) -> None:
        self.inner.close()


class DetectorDeath(Fault):
    """The imaging pipeline's detector dies mid-sweep. The detector watchdog must hold after 0.3 s of silence and
    stop after 1.0 s. The onset is the last detection delivered to the job: one frame period before the first
    detection that did not come (results are due one period after their request, one request a period)."""

    name = "detector_dies"
    category: ClassVar[FaultCategory] = "detector"
    stop_rules = (Rule.DETECTOR,)
    description = "detector dies during the sweep"

    def __init__(self) -> None:
        super().__init__()
        self.pipeline: DeadImaging | None = None
        self.frame_period_s = 0.1

    def inject(self, job: ScanJob) -> None:
        robot = install(job)

        def tick_time_s() -> float:  # the time of the tick's reading (imaging runs after the physics step)
            return robot.true_observation.time_s if robot.true_observation is not None else float(robot.time_s)

        self.pipeline = DeadImaging(job.imaging, tick_time_s(), tick_time_s)
        self.frame_period_s = 1.0 / job.plan.frame_rate_hz
        job.imaging = self.pipeline

    def silence_from_s(self) -> float | None:
        miss = None if self.pipeline is None else self.pipeline.first_miss_s
        return None if miss is None else miss - self.frame_period_s


class ContradictoryForceBound(QpSolver):
    """A solver that hands the real one the problem with an empty interval on the contact force (lower bound above
    the upper), so the contact QP is infeasible every tick. Free-motion problems (no force variable) pass."""

    def __init__(self, inner: QpSolver, force_index: int) -> None:
        self.inner, self.force_index = inner, force_index
        self.name = inner.name
        self.failed_solves = 0

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, problem: QpProblem) -> QpSolution:
        if problem.nu <= self.force_index:
            return self.inner.solve(problem)
        i = self.force_index
        lb, ub = problem.lb[i], problem.ub[i]
        problem.lb[i], problem.ub[i] = 5.0, 1.0  # f_n in [5, 1] N: no u satisfies (11b)
        try:
            solution = self.inner.solve(problem)
        finally:
            problem.lb[i], problem.ub[i] = lb, ub
        if not solution.status.ok:
            self.failed_solves += 1
        return solution


class UnsolvableQp(Fault):
    """The contact QP becomes infeasible (contradictory force bounds): hold at once, stop after N failed ticks.
    The onset is the first failed solve (set by the runner)."""

    name = "unsolvable_qp"
    category: ClassVar[FaultCategory] = "qp"
    stop_rules = (Rule.QP_FAILURE,)
    description = "unsolvable QP (contradictory force bounds)"

    def inject(self, job: ScanJob) -> None:
        controller = job.controller
        if controller.contact.n_c == 0:
            raise FaultInjectionError("the unsolvable-QP fault needs the contact QP: inject it while pressing")
        controller.solver = ContradictoryForceBound(controller.solver, job.model.n)


FAULTS: dict[str, Callable[[], Fault]] = {
    "rigid_obstacle": RigidObstacle,
    "ramping_push_out": lambda: RampingPush(rate_n_s=40.0, direction="out"),
    "runaway_force": RunawayForce,
    "frozen_sensor": FrozenSensor,
    "nan_sensor": NanSensor,
    "saturated_sensor": SaturatedSensor,
    "backend_silent": BackendSilence,
    "detector_dies": DetectorDeath,
    "unsolvable_qp": UnsolvableQp,
}
"""The faults of the docs' table (each with a test), in its order; fresh instances from the factories."""

OBSERVATIONS: dict[str, Callable[[], Fault]] = {
    "obstacle_ahead": lambda: RigidObstacle(gap_mm=1.0, height_mm=3.0),
    "ramping_push_in": lambda: RampingPush(rate_n_s=10.0, direction="in"),
}
"""Faults no rule stops (or not for the fault's own reason), kept to measure what happens (docs/safety.md)."""


def all_faults() -> list[Fault]:
    """One fresh instance of every fault of the table, in its order."""
    return [make() for make in FAULTS.values()]


# --- running a fault and measuring the reaction -------------------------------------------------------------------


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


class _Recorder:
    """Collects the trace and the measurements tick by tick.

    For force faults a shadow ``SafetyMonitor`` (the job's limits, sensor and watchdog rules off) checks the
    simulated world's own wrench and the true pose every tick: its first STOP is when the world broke a limit."""

    def __init__(self, job: ScanJob, fault: Fault) -> None:
        self.job, self.fault = job, fault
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
            replace(cfg, sensor=replace(cfg.sensor, enabled=False), watchdog=replace(cfg.watchdog, enabled=False))
        )
        self._shadow.start(job.robot.time_s, job.monitor.phase)

    def tick(self, obs_time_s: float, tick: Any) -> None:
        job, fault = self.job, self.fault
        robot: FaultyRobot = cast(Any, job.robot)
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
        if isinstance(fault, RigidObstacle) and self.first_touch_s is None and fault.touching(job):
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


def run_fault(
    job: ScanJob,
    fault: Fault,
    *,
    until: RunUntil = "ended",
    after_stop_s: float = 0.05,
    max_run_s: float = 40.0,
    acknowledge_by: str | None = "fault-injection run",
) -> FaultOutcome:
    """Inject ``fault`` into ``job`` (started, sweeping) and step it: ``until="ended"`` runs to the end of the scan
    (lift-off, retract, aborted), ``"stop"`` ``after_stop_s`` past the STOP verdict. ``max_run_s`` of simulated
    time bounds a run whose reaction never comes. At the end a latched monitor is acknowledged by
    ``acknowledge_by`` (None: left latched) to show that this releases the latch and restarts nothing."""
    if job.done or job.procedure.status.phase is not ScanPhase.SWEEP:
        raise FaultInjectionError(
            f"faults are injected into a sweeping scan; the job is in {job.procedure.status.phase.value}"
        )
    install(job)
    wall0 = time.perf_counter()
    events_before = len(job.safety_events)
    transitions_before = len(job.procedure.status.transitions)
    injected_s = job.robot.time_s
    fault.inject(job)
    recorder = _Recorder(job, fault)
    while not job.done:
        obs_time_s = job.robot.time_s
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
        job.monitor.acknowledge(acknowledge_by, job.robot.time_s)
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


def _onset(fault: Fault, recorder: _Recorder, injected_s: float) -> float | None:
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

    Needs ``imaging="inline"`` (a forked copy must not share the imaging process's queues with its parent).
    With ``fork=False`` every run starts its own scan from scratch (slower, for systems without fork)."""

    def __init__(self, plan: ScanPlan, settle_s: float = 0.5, fork: bool = True) -> None:
        if fork and plan.imaging != "inline":
            raise FaultInjectionError(f"a forked scan needs imaging='inline', got imaging={plan.imaging!r}")
        self.plan, self.settle_s, self.fork = plan, settle_s, fork
        self.job: ScanJob | None = None
        self.reach_wall_s = 0.0

    def _sweeping_job(self) -> ScanJob:
        t0 = time.perf_counter()
        job = ScanJob(self.plan)
        job.start()
        install(job)
        sweep_from: float | None = None
        while not job.done:
            phase = job.procedure.status.phase
            if phase is ScanPhase.SWEEP:
                sweep_from = job.robot.time_s if sweep_from is None else sweep_from
                if job.robot.time_s - sweep_from >= self.settle_s:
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
        return job

    def start(self) -> None:
        if self.fork and self.job is None:
            self.job = self._sweeping_job()

    def run(self, fault: Fault, **options: Any) -> FaultOutcome:
        if not self.fork:
            job = self._sweeping_job()
            try:
                return run_fault(job, fault, **options)
            finally:
                job.close()
        self.start()
        sweeping = self.job
        assert sweeping is not None
        return in_forked_copy(lambda: run_fault(sweeping, fault, **options))

    def close(self) -> None:
        if self.job is not None:
            self.job.close()
            self.job = None


def _quaternion_xyzw(R: FloatArray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(R).as_quat()]
