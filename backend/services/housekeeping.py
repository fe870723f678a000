"""The backend's housekeeping thread: reconciliation every ``worker.reconcile_period_s``, a WAL checkpoint every
``wal_checkpoint_period_s`` and once more at shutdown. Neither may stop the other: a failure is logged and the
next round tries again."""

from __future__ import annotations

import logging
import threading
import time

from sqlalchemy import Engine

from backend.db import wal
from backend.services.reconcile import Reconciler

log = logging.getLogger(__name__)


class Housekeeper:
    def __init__(self, reconciler: Reconciler, engine: Engine, reconcile_period_s: float, checkpoint_period_s: float):
        self._reconciler = reconciler
        self._engine = engine
        self._reconcile_period_s = reconcile_period_s
        self._checkpoint_period_s = checkpoint_period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="housekeeping", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """End the thread, then checkpoint a last time (after the workers and the audit sink have written)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(30.0)
        self.checkpoint()

    def checkpoint(self) -> wal.WalCheckpoint | None:
        try:
            return wal.checkpoint(self._engine)
        except Exception:
            log.exception("WAL checkpoint failed")
            return None

    def _run(self) -> None:
        next_checkpoint = time.monotonic() + self._checkpoint_period_s
        while not self._stop.wait(self._reconcile_period_s):
            try:
                self._reconciler.run_once()
            except Exception:
                log.exception("reconciliation pass failed; next in %g s", self._reconcile_period_s)
            if time.monotonic() >= next_checkpoint:
                self.checkpoint()
                next_checkpoint = time.monotonic() + self._checkpoint_period_s
