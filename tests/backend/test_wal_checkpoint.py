"""SQLite's WAL is checkpointed and truncated: after writes the -wal file has grown; a checkpoint empties it, the
rows are in the database file, and the app's shutdown checkpoints by itself."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select, text

from backend.api.app import build_state, create_app
from backend.db import migrate, wal
from backend.db.engine import make_engine
from backend.db.tables import AuditEvent
from backend.services import audit
from tests.backend.conftest import make_settings


@pytest.fixture
def sqlite_engine(tmp_path: Path) -> Engine:
    engine = make_engine(f"sqlite:///{tmp_path / 'wal.db'}")
    migrate.upgrade(engine)
    return engine


def _write_rows(engine: Engine, n: int) -> None:
    from sqlalchemy.orm import Session

    with Session(engine) as db:
        for i in range(n):
            audit.record(db, None, "read", "scan", i, {"padding": "x" * 200}, username="wal-test")
            if i % 50 == 0:
                db.commit()
        db.commit()


def _wal_file(engine: Engine) -> Path:
    assert engine.url.database is not None
    return Path(engine.url.database + "-wal")


def test_checkpoint_truncates_the_wal(sqlite_engine: Engine) -> None:
    _write_rows(sqlite_engine, 500)
    wal_file = _wal_file(sqlite_engine)
    before = wal_file.stat().st_size
    assert before > 0, "the writes went to the WAL"
    result = wal.checkpoint(sqlite_engine)
    assert result is not None and not result.busy
    assert wal_file.stat().st_size == 0
    with sqlite_engine.connect() as conn:  # the rows are in the database itself
        count = conn.scalar(select(func.count()).select_from(AuditEvent).where(AuditEvent.username == "wal-test"))
        assert count == 500
    sqlite_engine.dispose()


def test_a_reader_holding_a_snapshot_is_reported_busy(sqlite_engine: Engine) -> None:
    _write_rows(sqlite_engine, 100)
    reader = sqlite_engine.raw_connection()
    try:
        reader.execute("PRAGMA busy_timeout=50")  # ours: the checkpoint waits this long for the reader
        reader.execute("BEGIN")
        reader.execute("SELECT count(*) FROM audit_events").fetchone()  # holds its snapshot open
        _write_rows(sqlite_engine, 100)
        with sqlite_engine.connect() as conn:
            conn.exec_driver_sql("PRAGMA busy_timeout=50")
            row = conn.execute(text("PRAGMA wal_checkpoint(TRUNCATE)")).one()
        assert row[0] == 1, "a reader on an old snapshot blocks the truncation"
    finally:
        reader.rollback()
        reader.close()
    result = wal.checkpoint(sqlite_engine)
    assert result is not None and not result.busy and _wal_file(sqlite_engine).stat().st_size == 0
    sqlite_engine.dispose()


def test_postgresql_has_nothing_to_checkpoint() -> None:
    assert wal.checkpoint(make_engine("postgresql+psycopg://nobody@127.0.0.1:1/none")) is None


def test_the_app_checkpoints_at_shutdown(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'app.db'}"
    engine = make_engine(url)
    migrate.upgrade(engine)
    engine.dispose()
    state = build_state(make_settings(url, tmp_path))
    with TestClient(create_app(state=state)):
        _write_rows(state.engine, 200)
        assert _wal_file(state.engine).stat().st_size > 0
    assert _wal_file(state.engine).stat().st_size == 0, "the last thing the backend does is empty its WAL"
    state.engine.dispose()
