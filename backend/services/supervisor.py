"""Runs scans: one control worker process per active scan, supervised, with its events recorded.

``launch`` spawns the worker; its events become scan events (state, safety, errors) and, at the end, the
report and the artifact rows; if it dies, the scan is aborted with the reason and whatever it recorded so far
is registered (as incomplete) so it stays readable — the files in the scan's folder and the scan job's ``frames/``
directory (``sonospine.frames/1``), listed as ``frames`` by its header, complete only if its writer closed it.
``stop_robot`` reaches the worker without touching the database first, so an emergency stop never waits behind
anything else.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from backend.artifacts import ArtifactStore
from backend.db.engine import DATABASE_UNAVAILABLE, session_scope
from backend.db.tables import ScanEventKind, ScanState
from backend.errors import WorkerError
from backend.services import scan_files, scans
from backend.services.telemetry import TelemetryHub
from backend.services.worker_process import WorkerExit, WorkerProcess
from backend.settings import WorkerSettings
from controller import warmup
from controller.worker.protocol import Error, LiveFrame, Message, SafetyNotice, Start, StateChanged, Telemetry

log = logging.getLogger(__name__)

WORKER_LOG = scan_files.WORKER_LOG
FINISH_ATTEMPTS = 5


@dataclass(frozen=True)
class UnrecordedExit:
    """A worker's end that could not be written (the database was unavailable every attempt); kept to retry."""

    scan_id: int
    info: WorkerExit
    reason: str | None


class Supervisor:
    def __init__(
        self,
        settings: WorkerSettings,
        session_factory: sessionmaker[Session],
        store: ArtifactStore,
        hub: TelemetryHub,
    ) -> None:
        self._settings = settings
        self._sessions = session_factory
        self._store = store
        self._hub = hub
        self._lock = threading.Lock()
        self._by_scan: dict[int, WorkerProcess] = {}
        self._by_robot: dict[int, WorkerProcess] = {}
        self._robot_of: dict[int, int] = {}
        self._starting: set[int] = set()  # scans being started: running in the database, their worker not yet here
        self._unrecorded: dict[int, UnrecordedExit] = {}
        self._kernels_cached = False  # numba's cache of the control kernels seen complete (it then stays so)

    # commands ------------------------------------------------------------------------------------------------------

    def launch(self, plan: scans.RunPlan) -> WorkerProcess:
        directory = self._store.scan_dir(plan.scan_id)
        directory.mkdir(parents=True, exist_ok=True)
        start = Start(
            scan_id=plan.scan_id,
            job=plan.job,
            params={**self._settings.job_params, **plan.params},
            artifact_dir=str(directory),
            telemetry_hz=self._settings.telemetry_hz,
            backend_silence_s=self._settings.backend_silence_s,
            realtime=self._settings.realtime,
            # Real hardware keeps its period in the real-time class; a simulated robot runs on its own clock,
            # whose results do not depend on wall time, and stays in the normal class with the rest of the machine.
            rt_priority=self._settings.rt_priority if _drives_hardware(plan) else 0,
            # The robot's side of "one owner": a worker left from a backend that died holds this until it exits.
            robot_lease=str(self.lease_path(plan.robot_id)),
            lease_wait_s=min(self._settings.stop_grace_s, self._settings.startup_timeout_s / 2),
        )
        worker = WorkerProcess(
            start,
            self.launch_settings(),
            on_event=self._on_event,
            on_telemetry=self._on_telemetry,
            on_exit=self._on_exit,
            log_path=directory / WORKER_LOG,
        )
        self._hub.reset(plan.scan_id)
        with self._lock:
            if plan.robot_id in self._by_robot:
                raise WorkerError(f"robot {plan.robot_id} already has a worker (scan {self._robot_of[plan.robot_id]})")
            self._by_scan[plan.scan_id] = worker
            self._by_robot[plan.robot_id] = worker
            self._robot_of[plan.robot_id] = plan.scan_id
        try:
            worker.launch()
        except Exception:
            self._forget(plan.scan_id)
            raise
        return worker

    def launch_settings(self) -> WorkerSettings:
        """The settings a new worker is judged by: a longer start-up limit while numba's kernel cache is not built
        (the worker then compiles the kernels in its set-up; a first scan must not be aborted for that)."""
        if self._kernels_cached or self._settings.cold_start_allowance_s == 0:
            return self._settings
        self._kernels_cached = warmup.kernel_cache_ready()
        if self._kernels_cached:
            return self._settings
        limit_s = self._settings.startup_timeout_s + self._settings.cold_start_allowance_s
        log.warning(
            "numba's cache of the control kernels is not built (run `python -m controller.warmup`); the worker "
            "compiles them: its start-up limit is %g s",
            limit_s,
        )
        return self._settings.model_copy(update={"startup_timeout_s": limit_s})

    def lease_path(self, robot_id: int) -> Path:
        """The robot's lease file (controller.worker.lease), beside the artifacts so that it is on this machine."""
        return self._store.root / "leases" / f"robot-{robot_id}.lock"

    def stop_robot(self, robot_id: int, reason: str) -> int | None:
        """Controlled stop of whatever the robot is doing; returns the scan id it reached, if any."""
        with self._lock:
            worker = self._by_robot.get(robot_id)
        if worker is None:
            return None
        worker.request_stop(reason, abort=True)
        return worker.scan_id

    def stop_scan(self, scan_id: int, reason: str, *, abort: bool) -> bool:
        with self._lock:
            worker = self._by_scan.get(scan_id)
        if worker is None:
            return False
        worker.request_stop(reason, abort=abort)
        return True

    def worker(self, scan_id: int) -> WorkerProcess | None:
        with self._lock:
            return self._by_scan.get(scan_id)

    def active_scan_ids(self) -> list[int]:
        with self._lock:
            return list(self._by_scan)

    def accounted_scan_ids(self) -> set[int]:
        """Scans this backend answers for: a live worker, a start under way, or an end waiting to be recorded.
        An active scan in the database that is none of these has no worker here (``backend.services.reconcile``)."""
        with self._lock:
            return set(self._by_scan) | self._starting | set(self._unrecorded)

    @contextmanager
    def starting(self, scan_id: int) -> Iterator[None]:
        """Around a start: from before its record says running until its worker is here (or the start failed)."""
        with self._lock:
            self._starting.add(scan_id)
        try:
            yield
        finally:
            with self._lock:
                self._starting.discard(scan_id)

    def shutdown(self, timeout_s: float | None = None) -> None:
        """Stop every running scan (controlled), wait for the workers, kill the ones that don't finish."""
        with self._lock:
            workers = list(self._by_scan.values())
        for worker in workers:
            worker.request_stop("the backend is shutting down", abort=True)
        deadline = self._settings.stop_grace_s if timeout_s is None else timeout_s
        for worker in workers:
            if not worker.wait(deadline):
                worker.kill("the backend is shutting down and the worker did not stop in time")
                worker.wait(5.0)

    # worker callbacks (worker threads) -------------------------------------------------------------------------------

    def _forget(self, scan_id: int) -> None:
        with self._lock:
            worker = self._by_scan.pop(scan_id, None)
            for robot_id, sid in list(self._robot_of.items()):
                if sid == scan_id:
                    del self._robot_of[robot_id]
                    if self._by_robot.get(robot_id) is worker:
                        del self._by_robot[robot_id]

    def _on_telemetry(self, worker: WorkerProcess, message: Telemetry | LiveFrame) -> None:
        """Telemetry samples and live-frame previews (``type`` ``telemetry`` | ``frame``) go out as they came."""
        body = asdict(message)
        body["type"] = message.TYPE
        body["scan_id"] = worker.scan_id
        self._hub.publish(worker.scan_id, body)

    def _on_event(self, worker: WorkerProcess, message: Message) -> None:
        scan_id = worker.scan_id
        if isinstance(message, StateChanged):
            kind, text, data = ScanEventKind.state, f"job state {message.state}", {}
            self._hub.publish(scan_id, {"type": "state", "scan_id": scan_id, "state": message.state})
            state, time_s = message.state, message.time_s
        elif isinstance(message, SafetyNotice):
            kind, text, data, state, time_s = ScanEventKind.safety, message.message, message.data, None, message.time_s
            data = {"kind": message.kind, **data}
            self._hub.publish(scan_id, {"type": "safety", "scan_id": scan_id, **asdict(message)})
        elif isinstance(message, Error):
            kind, text, data, state, time_s = ScanEventKind.error, message.message, {"kind": message.kind}, None, None
        else:
            return  # hello, heartbeats, done (handled at exit)
        with session_scope(self._sessions) as db:
            scans.record_worker_event(db, scan_id, kind, text, state=state, time_s=time_s, data=data)

    def _on_exit(self, worker: WorkerProcess, info: WorkerExit) -> None:
        scan_id = worker.scan_id
        finished = info.done is not None and info.returncode == 0 and not info.errors
        if not finished:
            reason: str | None = info.reason
        elif info.done is not None and info.done.aborted:  # it exited cleanly, after a stop that is an abort
            reason = info.done.stop_reason or "stopped by the control job"
        else:
            reason = None
        try:
            for attempt in range(1, FINISH_ATTEMPTS + 1):  # the record must not stay "stopping" over a hiccup
                try:
                    state = self._finish(scan_id, info, reason)
                    break
                except DATABASE_UNAVAILABLE as e:
                    if attempt == FINISH_ATTEMPTS:
                        # Kept, not lost: the reconciliation retries it until the database answers, so the scan
                        # still ends in a final state (its robot stays blocked by its record until then).
                        log.error("could not record the end of scan %s (%s); will retry", scan_id, e)
                        with self._lock:
                            self._unrecorded[scan_id] = UnrecordedExit(scan_id, info, reason)
                        return
                    log.warning("recording the end of scan %s failed (attempt %d); retrying", scan_id, attempt)
                    time.sleep(0.5 * attempt)
            self._hub.end(scan_id, state.value, reason)
            log.info("scan %s ended %s (%s)", scan_id, state.value, info.reason)
        finally:
            self._forget(scan_id)

    def retry_unrecorded(self) -> list[int]:
        """Record the ends that could not be written before; returns the scans now recorded."""
        with self._lock:
            pending = list(self._unrecorded.values())
        recorded = []
        for item in pending:
            try:
                state = self._finish(item.scan_id, item.info, item.reason)
            except DATABASE_UNAVAILABLE as e:
                log.warning("recording the end of scan %s still fails: %s", item.scan_id, e)
                break  # the database is still unavailable: the others would fail alike
            with self._lock:
                self._unrecorded.pop(item.scan_id, None)
            self._hub.end(item.scan_id, state.value, item.reason)
            log.info("scan %s ended %s (recorded late: %s)", item.scan_id, state.value, item.info.reason)
            recorded.append(item.scan_id)
        return recorded

    def _finish(self, scan_id: int, info: WorkerExit, reason: str | None) -> ScanState:
        with session_scope(self._sessions) as db:
            scan_files.register(db, self._store, scan_id, info.done)
            report = info.done.result if info.done is not None else None
            if info.done is not None:
                scans.record_worker_event(
                    db, scan_id, ScanEventKind.state, "worker finished", data={"loop": info.done.loop}
                )
            return scans.finish(db, scan_id, report=report, reason=reason, may_have_moved=info.loop_ran)


def _drives_hardware(plan: scans.RunPlan) -> bool:
    robot = plan.params.get("robot")
    return isinstance(robot, dict) and robot.get("kind", "sim") != "sim"
