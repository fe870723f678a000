"""Group commit for read-audit entries: reads enqueue, one thread commits them in batches.

A read of patient data must be recorded, but it must not cost a disk sync of its own (with SQLite in
``synchronous=FULL`` a commit is an fsync, several milliseconds): entries are committed together at most
``period_s`` after the read. A backend crash can lose the reads of that last fraction of a second; changes
(create/update/start/stop) are not affected — their audit entries commit in the same transaction as the change.
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import Any

from sqlalchemy import insert
from sqlalchemy.orm import Session, sessionmaker

from backend.db.tables import AuditEvent

log = logging.getLogger(__name__)

SINK_KEY = "audit_sink"


class AuditSink:
    def __init__(self, sessions: sessionmaker[Session], period_s: float = 0.05) -> None:
        self._sessions = sessions
        self._period_s = period_s
        self._queue: queue.SimpleQueue[dict[str, Any] | threading.Event | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="audit-sink", daemon=True)
        self.written = 0

    def start(self) -> None:
        if not self._thread.is_alive():  # an app may run its lifespan more than once
            self._thread = threading.Thread(target=self._run, name="audit-sink", daemon=True)
            self._thread.start()

    def put(self, entry: dict[str, Any]) -> None:
        self._queue.put(entry)

    def flush(self, timeout_s: float = 10.0) -> None:
        """Return once everything enqueued before the call is committed."""
        if not self._thread.is_alive():
            return
        done = threading.Event()
        self._queue.put(done)
        done.wait(timeout_s)

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(10.0)

    def _run(self) -> None:
        stop = False
        while not stop:
            batch: list[dict[str, Any]] = []
            waiters: list[threading.Event] = []
            item = self._queue.get()
            while True:
                if item is None:
                    stop = True
                elif isinstance(item, threading.Event):
                    waiters.append(item)
                else:
                    batch.append(item)
                try:
                    item = self._queue.get(timeout=self._period_s if batch and not waiters and not stop else 0.0)
                except queue.Empty:
                    break
                if len(batch) >= 500:
                    self._queue.put(item)  # keep it for the next batch
                    break
            self._write(batch)
            for waiter in waiters:
                waiter.set()

    def _write(self, batch: list[dict[str, Any]]) -> None:
        if not batch:
            return
        try:
            with self._sessions() as db:
                db.execute(insert(AuditEvent), batch)  # one executemany, no ORM objects
                db.commit()
            self.written += len(batch)
        except Exception:  # never lose silently: say what could not be written
            log.exception("could not write %d read-audit entries: %s", len(batch), batch[:3])
