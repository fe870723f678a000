"""Reconciliation: the database's active scans against the workers that really run, at start-up and periodically.

A scan recorded ``running`` or ``stopping`` that this backend does not supervise has no worker here: the backend
that started it died (``kill -9``, a power cut) or could not record its end. Its worker, if it is still alive,
stopped by itself when the backend fell silent (``controller.worker.pulse``) and is lifting off and retracting;
it holds its robot's lease (``controller.worker.lease``) until its process ends. So, per such scan:

1. while the robot's lease is held, wait (the scan stays active, so its robot stays blocked in the database);
   a holder still there ``leftover_wait_s`` after it was first seen is stopped (SIGKILL, a controller worker only);
2. once the lease is free: register the files the worker left in the scan's folder (the same function as a live
   exit, ``backend.services.scan_files``), store the report its ``result.json`` holds (the result page shows the
   partial result), and end the scan aborted with the worker's own stop reason — which latches its robot
   (``backend.services.stop_latch``): a person checks the robot before the next scan.

Each pass first retries what could not be written earlier: deferred records of robot stops and worker ends
(``DeferredWrites``, ``Supervisor.retry_unrecorded``), so a stop always ends in a final state.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.artifacts import ArtifactStore
from backend.db.engine import DATABASE_UNAVAILABLE, session_scope
from backend.db.tables import ACTIVE_SCAN_STATES, Scan
from backend.services import scan_files, scans
from backend.services.supervisor import Supervisor
from backend.services.telemetry import TelemetryHub
from backend.settings import WorkerSettings
from controller.worker.lease import lease_holder

log = logging.getLogger(__name__)

WORKER_MODULE = "controller.worker"  # what a leftover worker's command line names (``python -m controller.worker``)


@dataclass(frozen=True)
class _Deferred:
    what: str
    write: Callable[[Session], object]


class DeferredWrites:
    """Records that must not be lost but could not be written when they happened (the database unavailable);
    retried in order, each in its own transaction, until they succeed."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list[_Deferred] = []

    def add(self, what: str, write: Callable[[Session], object]) -> None:
        with self._lock:
            self._items.append(_Deferred(what, write))
        log.warning("deferred until the database answers: %s", what)

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def retry(self, sessions: sessionmaker[Session]) -> int:
        """Write what can be written now; returns how many were written. Stops at the first that still fails."""
        written = 0
        while True:
            with self._lock:
                if not self._items:
                    return written
                item = self._items[0]
            try:
                with session_scope(sessions) as db:
                    item.write(db)
            except DATABASE_UNAVAILABLE as e:
                log.warning("still cannot write %s: %s", item.what, e)
                return written
            except Exception:  # a record that can never be written must not block the ones behind it
                log.exception("dropping the deferred record %s", item.what)
            with self._lock:
                self._items.remove(item)
            written += 1


@dataclass(frozen=True)
class Ended:
    """A scan this pass ended: its id, the reason recorded, how many artifacts were registered, whether a report."""

    scan_id: int
    reason: str
    artifacts: int
    report: bool


@dataclass
class PassResult:
    ended: list[Ended] = field(default_factory=list)
    waiting: dict[int, int] = field(default_factory=dict)  # scan id -> pid still holding its robot's lease
    late_records: int = 0  # deferred records and worker ends written this pass


class Reconciler:
    def __init__(
        self,
        settings: WorkerSettings,
        sessions: sessionmaker[Session],
        store: ArtifactStore,
        supervisor: Supervisor,
        hub: TelemetryHub,
    ) -> None:
        self._settings = settings
        self._sessions = sessions
        self._store = store
        self._supervisor = supervisor
        self._hub = hub
        self.deferred = DeferredWrites()
        self._held_since: dict[int, float] = {}  # scan id -> when its robot's lease was first seen held
        self._stopped: dict[int, int] = {}  # scan id -> pid of the leftover worker this backend had to kill
        self._started_at = time.time()
        self._lock = threading.Lock()  # one pass at a time (start-up and the periodic thread)

    def run_once(self) -> PassResult:
        with self._lock:
            result = PassResult()
            result.late_records = self.deferred.retry(self._sessions) + len(self._supervisor.retry_unrecorded())
            with session_scope(self._sessions) as db:
                rows = db.execute(
                    select(Scan.id, Scan.robot_id, Scan.started_at).where(Scan.state.in_(ACTIVE_SCAN_STATES))
                ).all()
            accounted = self._supervisor.accounted_scan_ids()  # after the read: a start under way is in it
            for scan_id, robot_id, started_at in rows:
                if scan_id in accounted:
                    continue
                try:
                    holder = self._leftover(scan_id, robot_id)
                    if holder is not None:
                        result.waiting[scan_id] = holder
                        continue
                    restarted = started_at is None or started_at.timestamp() < self._started_at
                    ended = self._end(scan_id, restarted)
                except Exception:  # one scan's trouble (a folder it cannot read) must not hold up the others
                    log.exception("reconciling scan %s failed; the next pass tries again", scan_id)
                    continue
                if ended is not None:
                    result.ended.append(ended)
            for scan_id in list(self._held_since):
                if scan_id not in result.waiting:
                    del self._held_since[scan_id]
            return result

    # per scan ---------------------------------------------------------------------------------------------------

    def _leftover(self, scan_id: int, robot_id: int) -> int | None:
        """The pid of a worker still holding the scan's robot, after stopping it if it held on too long."""
        path = self._supervisor.lease_path(robot_id)
        pid = lease_holder(path)
        if pid is None:
            return None
        now = time.monotonic()
        since = self._held_since.setdefault(scan_id, now)
        waited_s = now - since
        if waited_s == 0.0:
            log.warning("scan %s: a worker (pid %s) from before still drives robot %s; waiting", scan_id, pid, robot_id)
        if waited_s < self._settings.leftover_wait_s:
            return pid
        if pid in self._stopped.values():
            pass  # killed already: its lock goes with its process
        elif _is_worker(pid):
            log.error("scan %s: worker %s kept robot %s %.0f s; killing it", scan_id, pid, robot_id, waited_s)
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
            self._stopped[scan_id] = pid
        elif scan_id not in self._stopped:
            self._stopped[scan_id] = -1  # said once
            log.error(
                "scan %s: robot %s's lease is held by pid %s, not a control worker; not signalled",
                scan_id,
                robot_id,
                pid,
            )
        return lease_holder(path)  # the kernel frees the lock as the process ends; the next pass sees it otherwise

    def _end(self, scan_id: int, restarted: bool) -> Ended | None:
        """Register what the worker left and end the scan; None if it ended meanwhile (its worker's end was
        recorded between this pass's read and now)."""
        left = scan_files.read_left_result(self._store, scan_id)
        how = left.stop_reason or (f"no stop reason recorded ({left.problem})" if left.problem else "it ran to its end")
        killed = self._stopped.pop(scan_id, None)
        if killed is not None and killed > 0:
            how = f"killed by the backend (pid {killed}) after holding its robot {self._settings.leftover_wait_s:g} s"
        reason = f"{'backend restarted' if restarted else 'its worker is gone'}; worker ended: {how}"
        with session_scope(self._sessions) as db:
            if scans.load(db, scan_id).state not in ACTIVE_SCAN_STATES:
                return None
            count = scan_files.register(db, self._store, scan_id, None)
            state = scans.finish(db, scan_id, report=left.report, reason=reason)
        self._hub.end(scan_id, state.value, reason)
        has_report = left.report is not None
        log.warning("scan %s ended %s: %s (%d artifacts, report %s)", scan_id, state.value, reason, count, has_report)
        return Ended(scan_id, reason, count, has_report)


def _is_worker(pid: int) -> bool:
    """Whether ``pid`` is a control worker (never signal a process that merely reused a worker's pid)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return WORKER_MODULE.encode() in argv
