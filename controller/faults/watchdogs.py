"""Faults the watchdogs catch: a silent backend, a dead detector, an unsolvable QP."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar

from controller.faults.base import Fault, FaultCategory, FaultInjectionError
from controller.qp.problem import QpProblem
from controller.qp.solution import QpSolution
from controller.qp.solvers import QpSolver
from controller.safety import Rule
from controller.scan.detection import DetectionError, DetectionPipeline, DetectionResult
from controller.sensing.ultrasound import UltrasoundImage

if TYPE_CHECKING:
    from controller.faults.rig import FaultRig
    from controller.scan.job import ScanJob


class BackendSilence(Fault):
    """The backend stops sending heartbeats (``ScanJob.set_link_alive(False)``); the monitor must stop within
    ``watchdog.heartbeat_timeout_s`` (200 ms) of the last heartbeat."""

    name = "backend_silent"
    category: ClassVar[FaultCategory] = "heartbeat"
    stop_rules = (Rule.HEARTBEAT,)
    description = "backend silent (no heartbeat)"

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        job.set_link_alive(False)


class SwitchableDetection:
    """The scan's ``DetectionPipeline`` behind a switch: a pass-through until ``kill``, then a detector that has died —
    nothing submitted is ever answered, and asking for a result raises ``DetectionError`` as ``ProcessDetection``
    does when its process has gone. ``first_miss_s`` is the time (``clock()``) of the first result asked for and
    not delivered."""

    def __init__(self, inner: DetectionPipeline) -> None:
        self.inner = inner
        self.died_at_s: float | None = None
        self.clock: Callable[[], float] | None = None
        self.unanswered = 0
        self.first_miss_s: float | None = None

    def kill(self, at_s: float, clock: Callable[[], float]) -> None:
        self.died_at_s, self.clock = at_s, clock

    def start(self) -> None:
        self.inner.start()

    def ready(self) -> bool:
        return self.inner.ready()  # it dies after starting

    def submit(self, image: UltrasoundImage) -> None:
        if self.died_at_s is None:
            self.inner.submit(image)
        else:
            self.unanswered += 1  # the image goes nowhere

    def result(self, seq: int, timeout_s: float = 30.0) -> DetectionResult:
        if self.died_at_s is None:
            return self.inner.result(seq, timeout_s)
        return self._miss(seq)

    def poll(self) -> list[DetectionResult]:
        return self.inner.poll() if self.died_at_s is None else []

    def _miss(self, seq: int) -> DetectionResult:
        if self.first_miss_s is None and self.clock is not None:
            self.first_miss_s = self.clock()
        raise DetectionError(f"the detector died at t = {self.died_at_s:.3f} s; image {seq} was never answered")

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
        self.pipeline: SwitchableDetection | None = None
        self.frame_period_s = 0.1

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        robot = rig.robot

        def tick_time_s() -> float:  # the time of the tick's reading (imaging runs after the physics step)
            return robot.true_observation.time_s if robot.true_observation is not None else robot.time_s

        self.pipeline = rig.detection
        self.pipeline.kill(tick_time_s(), tick_time_s)
        self.frame_period_s = 1.0 / job.ultrasound.frame_rate_hz

    def silence_from_s(self) -> float | None:
        miss = None if self.pipeline is None else self.pipeline.first_miss_s
        return None if miss is None else miss - self.frame_period_s


class ArmableSolver(QpSolver):
    """The scan's QP solver behind a pass-through; once ``arm``-ed with the contact force's index it hands the real
    solver the problem with an empty interval on the contact force (lower bound above the upper), so the contact QP
    is infeasible every tick. Free-motion problems (no force variable) pass."""

    def __init__(self, inner: QpSolver) -> None:
        self.inner = inner
        self.force_index: int | None = None
        self.name = inner.name
        self.failed_solves = 0

    def arm(self, force_index: int) -> None:
        self.force_index = force_index

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, problem: QpProblem) -> QpSolution:
        if self.force_index is None or problem.nu <= self.force_index:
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

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        if job.controller.contact.n_c == 0:
            raise FaultInjectionError("the unsolvable-QP fault needs the contact QP: inject it while pressing")
        rig.solver.arm(job.model.n)
