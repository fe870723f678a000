"""Fixtures for the backend tests: real SQLite and real PostgreSQL databases, migrated by alembic.

PostgreSQL: the server at 127.0.0.1:5432 (trust auth, user postgres). Each test session creates its own
database and drops it at the end. Without a server the PostgreSQL tests are skipped — except under CI=true,
where they fail instead (CI must never silently skip them).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import psycopg
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine

from backend.api.app import build_state, create_app
from backend.api.state import AppState
from backend.db import migrate
from backend.db.base import Base
from backend.db.engine import make_engine
from backend.db.tables import Role, User
from backend.security import hash_password, issue_token
from backend.services import auth_sessions
from backend.settings import AuthSettings, Settings, WorkerSettings

PG_HOST = os.environ.get("SONOSPINE_TEST_PG_HOST", "127.0.0.1")
PG_ADMIN_DSN = f"host={PG_HOST} port=5432 user=postgres dbname=postgres connect_timeout=3"
SECRET = "test-signing-key-not-for-production-0123456789"
SETUP_TOKEN = "test-setup-token"
PASSWORD = "correct horse battery"
PASSWORD_HASH = hash_password(PASSWORD)  # once: argon2 is slow on purpose


def postgres_reachable() -> str | None:
    """None if the server answers, else why not."""
    try:
        with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as conn:
            conn.execute("SELECT 1")
        return None
    except psycopg.Error as e:
        return str(e).strip().splitlines()[0]


def require_postgres() -> None:
    problem = postgres_reachable()
    if problem is None:
        return
    message = f"PostgreSQL at {PG_HOST}:5432 is not reachable ({problem})"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message + "; under CI the PostgreSQL tests must run (make postgres starts it)")
    pytest.skip(message)


def create_pg_database(prefix: str = "sonospine_test") -> str:
    name = f"{prefix}_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return f"postgresql+psycopg://postgres@{PG_HOST}:5432/{name}"


def drop_pg_database(url: str) -> None:
    name = url.rsplit("/", 1)[1]
    with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def _sqlite_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'sonospine.db'}"
    engine = make_engine(url)
    migrate.upgrade(engine)
    engine.dispose()
    yield url


@pytest.fixture(scope="session")
def _postgres_url() -> Iterator[str]:
    require_postgres()
    url = create_pg_database()
    engine = make_engine(url)
    migrate.upgrade(engine)
    engine.dispose()
    yield url
    drop_pg_database(url)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "sqlite_only: database-independent behaviour (worker supervision); run on SQLite only"
    )


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Every test that uses ``database_url`` runs on both databases, unless marked ``sqlite_only``."""
    if "database_url" not in metafunc.fixturenames:
        return
    params = [pytest.param("sqlite", id="sqlite")]
    if metafunc.definition.get_closest_marker("sqlite_only") is None:
        params.append(pytest.param("postgresql", id="postgresql", marks=pytest.mark.postgres))
    metafunc.parametrize("database_url", params, indirect=True)


@pytest.fixture
def database_url(request: pytest.FixtureRequest) -> Iterator[str]:
    """A migrated database, emptied after each test."""
    url: str = request.getfixturevalue("_sqlite_url" if request.param == "sqlite" else "_postgres_url")
    yield url
    engine = make_engine(url)
    try:
        _empty(engine)
    finally:
        engine.dispose()


def _empty(engine: Engine) -> None:
    # DELETE, not TRUNCATE: for the handful of rows a test leaves it is several times faster on PostgreSQL.
    with engine.begin() as conn:
        for table in reversed(Base.metadata.sorted_tables):
            conn.execute(table.delete())


def make_settings(database_url: str, tmp_path: Path, **worker: Any) -> Settings:
    worker_settings = {"scan_job": "hold", "realtime": True, "job_params": {"ticks": 40}, **worker}
    return Settings(
        data_dir=tmp_path / "data",
        database_url=database_url,
        artifact_dir=tmp_path / "artifacts",
        secret_key=SECRET,
        setup_token=SETUP_TOKEN,
        worker=WorkerSettings(**worker_settings),
    )


@pytest.fixture
def worker_options() -> dict[str, Any]:
    """Override in a test module to change the worker settings (e.g. the test job's ticks)."""
    return {}


@pytest.fixture
def state(database_url: str, tmp_path: Path, worker_options: dict[str, Any]) -> Iterator[AppState]:
    app_state = build_state(make_settings(database_url, tmp_path, **worker_options))
    yield app_state
    app_state.engine.dispose()


@pytest.fixture
def client(state: AppState) -> Iterator[TestClient]:
    with TestClient(create_app(state=state)) as test_client:
        yield test_client


@dataclass(frozen=True)
class Actor:
    user_id: int
    role: Role
    headers: dict[str, str]
    session_id: str = ""


def bearer(user_id: int, role: Role, session_id: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {issue_token(user_id, role, SECRET, 900, session_id=session_id)}"}


def signed_in_headers(state: AppState, user: User) -> dict[str, str]:
    """A new sign-in session for ``user`` (as a password sign-in would start) and its bearer header."""
    with state.sessions() as db:
        issued = auth_sessions.start(db, user, "test", AuthSettings())
        db.commit()
    return bearer(user.id, user.role, issued.session_id)


def _insert_users(state: AppState, specs: list[tuple[Role, str | None, bool]]) -> list[Actor]:
    with state.sessions() as db:
        users = [
            User(
                username=username or f"{role.value}-{uuid.uuid4().hex[:6]}",
                full_name=f"Test {role.value}",
                role=role,
                password_hash=PASSWORD_HASH,
                is_active=active,
            )
            for role, username, active in specs
        ]
        db.add_all(users)
        db.flush()
        # Each a signed-in session, as after POST /auth/token (tokens name their session, for revocation).
        issued = [auth_sessions.start(db, u, "test", AuthSettings()) for u in users]
        db.commit()  # one commit (one fsync) for all of them
        return [
            Actor(u.id, u.role, bearer(u.id, u.role, i.session_id), i.session_id)
            for u, i in zip(users, issued, strict=True)
        ]


@pytest.fixture
def make_user(state: AppState) -> Callable[..., Actor]:
    def make(role: Role, username: str | None = None, active: bool = True) -> Actor:
        return _insert_users(state, [(role, username, active)])[0]

    return make


@pytest.fixture
def actors(state: AppState) -> dict[Role, Actor]:
    """One signed-in user per role."""
    return {a.role: a for a in _insert_users(state, [(role, None, True) for role in Role])}


@pytest.fixture
def admin(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.admin].headers


PATIENT = {
    "mrn": "MRN-0001",
    "family_name": "Doe",
    "given_name": "Jane",
    "birth_date": "2009-04-12",
    "sex": "female",
    "height_cm": 160.0,
    "weight_kg": 52.0,
}


@pytest.fixture
def seeded(client: TestClient, admin: dict[str, str]) -> dict[str, int]:
    """A patient (BMI 20.3), a matching preset (18.5–25 → 10 N) and a simulated robot."""
    patient = client.post("/api/v1/patients", json=PATIENT, headers=admin)
    preset = client.post(
        "/api/v1/presets",
        json={"name": "normal", "bmi_min": 18.5, "bmi_max": 25.0, "target_force_n": 10.0},
        headers=admin,
    )
    robot = client.post("/api/v1/robots", json={"name": "sim-1", "kind": "sim"}, headers=admin)
    for response in (patient, preset, robot):
        assert response.status_code == 201, response.text
    return {"patient": patient.json()["id"], "preset": preset.json()["id"], "robot": robot.json()["id"]}
