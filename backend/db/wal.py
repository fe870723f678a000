"""SQLite's write-ahead log, kept small: ``PRAGMA wal_checkpoint(TRUNCATE)`` copies it into the database file and
empties it.

SQLite checkpoints by itself when the WAL passes 1000 pages, but only *passively*: while any reader holds an old
snapshot (a request in a transaction, the audit sink, a worker's event being recorded), the log cannot be reset and
keeps growing (issue 16 found it growing on a full disk), and a passive checkpoint never shrinks the file. A TRUNCATE
checkpoint waits (the busy timeout) for the readers to finish and leaves a 0-byte file. The backend runs it
periodically and at shutdown (``backend.services.housekeeping``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from sqlalchemy import Engine, text

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WalCheckpoint:
    """``PRAGMA wal_checkpoint``'s answer: ``busy`` (a reader or writer blocked the full checkpoint), the pages in
    the log and how many of them reached the database file (both 0 after a TRUNCATE that emptied the log)."""

    busy: bool
    log_pages: int
    checkpointed_pages: int


def uses_wal(engine: Engine) -> bool:
    if engine.dialect.name != "sqlite" or engine.url.database in (None, "", ":memory:"):
        return False
    with engine.connect() as conn:
        return str(conn.exec_driver_sql("PRAGMA journal_mode").scalar()).lower() == "wal"


def checkpoint(engine: Engine) -> WalCheckpoint | None:
    """Checkpoint and truncate the WAL; None when the engine is not SQLite in WAL mode (nothing to do)."""
    if not uses_wal(engine):
        return None
    with engine.connect() as conn:
        row = conn.execute(text("PRAGMA wal_checkpoint(TRUNCATE)")).one()
        conn.commit()
    result = WalCheckpoint(busy=bool(row[0]), log_pages=int(row[1]), checkpointed_pages=int(row[2]))
    if result.busy:
        copied, pages = result.checkpointed_pages, result.log_pages
        log.warning("WAL checkpoint blocked by a reader: %d of %d pages copied", copied, pages)
    return result
