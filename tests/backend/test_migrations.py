"""Migrations are the only way the schema is made: empty → head → base on SQLite and PostgreSQL, and the head
schema is exactly what the tables describe."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from backend.db import migrate
from backend.db.base import Base
from backend.db.engine import make_engine
from tests.backend.conftest import create_pg_database, drop_pg_database, require_postgres

TABLES = {
    "robot_calibrations",
    "users",
    "patients",
    "force_presets",
    "robots",
    "demonstration_sessions",
    "demonstrations",
    "gain_models",
    "scans",
    "scan_events",
    "scan_artifacts",
    "audit_events",
}


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def empty_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'empty.db'}"
        return
    require_postgres()
    url = create_pg_database("sonospine_migrations")
    yield url
    drop_pg_database(url)


def test_upgrade_to_head_and_back_to_base(empty_url: str) -> None:
    engine = make_engine(empty_url)
    try:
        assert migrate.current_revision(engine) is None
        migrate.upgrade(engine)
        assert migrate.current_revision(engine) == migrate.head_revision()
        assert set(inspect(engine).get_table_names()) >= TABLES
        with engine.connect() as connection:
            differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
        assert differences == [], f"tables and migrations disagree: {differences}"
        migrate.downgrade(engine, "base")
        assert migrate.current_revision(engine) is None
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        migrate.upgrade(engine)  # and up again: downgrade left nothing behind that blocks it
        assert migrate.current_revision(engine) == migrate.head_revision()
    finally:
        engine.dispose()


def test_the_app_refuses_a_database_that_is_not_migrated(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from backend.api.app import create_app
    from backend.errors import ConfigError
    from tests.backend.conftest import make_settings

    app = create_app(make_settings(f"sqlite:///{tmp_path / 'new.db'}", tmp_path))
    with pytest.raises(ConfigError, match="sonospine db upgrade"), TestClient(app):
        pass


def test_sqlite_runs_in_wal_mode_with_full_sync(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'x.db'}")
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()
