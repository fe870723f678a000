"""``sonospine bench api``: latency of ``GET /api/v1/scans`` at a fixed request rate with 10,000 scans stored.

A real server (``sonospine serve`` in its own process) on a fresh database (SQLite by default, or a temporary
PostgreSQL database with ``--postgres``); an open-loop client sends requests on a fixed schedule (so a slow
response delays no later request, and queueing shows up in the numbers), signed in as a clinician. Prints
JSON: latency percentiles measured from each request's send and from its scheduled time.
"""

from __future__ import annotations

import asyncio
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

bench = typer.Typer()


TARGET_P99_MS = 50.0
PG_ADMIN_DSN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres"


@dataclass(frozen=True)
class Sample:
    scheduled_s: float
    sent_s: float
    done_s: float
    status: int


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class Seeded:
    user_id: int
    session_id: str  # the clinician's sign-in session (access tokens name one)
    patient_id: int
    robot_id: int
    preset_id: int


def _seed(url: str, n_scans: int, seed: int) -> Seeded:
    """Migrate, then insert patients, a robot, a preset, a signed-in clinician and ``n_scans`` scans."""
    from sqlalchemy import insert

    from backend.db import migrate
    from backend.db.base import utcnow
    from backend.db.engine import make_engine, make_session_factory
    from backend.db.tables import ForcePreset, Patient, Robot, RobotKind, Role, Scan, ScanState, Sex, User
    from backend.security import hash_password
    from backend.services import auth_sessions
    from backend.settings import AuthSettings

    engine = make_engine(url)
    migrate.upgrade(engine)
    rng = random.Random(seed)
    with make_session_factory(engine)() as db:
        user = User(username="bench", role=Role.clinician, password_hash=hash_password("bench-password-0"))
        robot = Robot(name="sim-bench", kind=RobotKind.sim, calibration={})
        preset = ForcePreset(name="normal", bmi_min=18.5, bmi_max=25.0, target_force_n=10.0)
        patients = [
            Patient(
                mrn=f"B-{i:05d}",
                family_name=f"Bench{i}",
                given_name="Pat",
                birth_date=__import__("datetime").date(2005, 1, 1 + i % 28),
                sex=Sex.female,
                height_cm=160.0,
                weight_kg=50.0 + i % 10,
            )
            for i in range(200)
        ]
        db.add_all([user, robot, preset, *patients])
        db.flush()
        now = utcnow()
        states = [ScanState.done] * 8 + [ScanState.aborted, ScanState.queued]
        rows: list[dict[str, Any]] = [
            {
                "patient_id": patients[rng.randrange(len(patients))].id,
                "robot_id": robot.id,
                "preset_id": preset.id,
                "target_force_n": 10.0,
                "force_source": "preset",
                "job": "board",
                "state": rng.choice(states).value,
                "max_cobb_estimate_deg": round(rng.uniform(5, 45), 1),
                "created_by_id": user.id,
                "created_at": now,
                "report": {"schema": "sonospine.report/1", "curves": [], "max_cobb_estimate_deg": 20.0},
            }
            for _ in range(n_scans)
        ]
        db.execute(insert(Scan), rows)
        issued = auth_sessions.start(db, user, "bench", AuthSettings())
        db.commit()
        seeded = Seeded(user.id, issued.session_id, patients[0].id, robot.id, preset.id)
    engine.dispose()
    return seeded


def _percentiles(values_ms: list[float]) -> dict[str, float]:
    import numpy as np

    if not values_ms:
        return {}
    a = np.asarray(values_ms)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p90": round(float(np.percentile(a, 90)), 2),
        "p99": round(float(np.percentile(a, 99)), 2),
        "max": round(float(a.max()), 2),
        "mean": round(float(a.mean()), 2),
    }


class _Connection:
    """One keep-alive HTTP/1.1 connection. The load generator shares the 2 cores with the server, so it is a
    minimal client (a request line, headers, a Content-Length body): ~10× less CPU per request than httpx."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    async def get(self, request: bytes) -> int:
        self.writer.write(request)
        head = await self.reader.readuntil(b"\r\n\r\n")
        status = int(head.split(b" ", 2)[1])
        length = 0
        for line in head.split(b"\r\n"):
            if line[:15].lower() == b"content-length:":
                length = int(line[15:])
        await self.reader.readexactly(length)
        return status


async def _load(host: str, port: int, path: str, token: str, rate: float, total: int, progress: Any) -> list[Sample]:
    request = (
        f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {token}\r\n"
        "Accept: application/json\r\n\r\n"
    ).encode()
    idle: list[_Connection] = []
    samples: list[Sample] = []

    async def one(scheduled: float) -> None:
        sent = time.perf_counter()
        status = 0
        for attempt in range(2):  # a kept-alive connection the server has closed meanwhile gets one retry
            reused = bool(idle) and attempt == 0
            try:
                connection = idle.pop() if reused else _Connection(*await asyncio.open_connection(host, port))
                status = await connection.get(request)
                idle.append(connection)
                break
            except (OSError, asyncio.IncompleteReadError, ValueError):
                if not reused:
                    break
        samples.append(Sample(scheduled, sent, time.perf_counter(), status))
        progress.update(1)

    t0 = time.perf_counter() + 0.05
    tasks = []
    for i in range(total):
        scheduled = t0 + i / rate
        delay = scheduled - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        tasks.append(asyncio.create_task(one(scheduled)))
    await asyncio.gather(*tasks)
    for connection in idle:
        connection.writer.close()
    return samples


@bench.command("api")
def bench_api(
    scans: int = typer.Option(10_000, min=1, help="Scans in the database."),
    rate: float = typer.Option(100.0, min=1, help="Requests per second (open loop)."),
    duration: float = typer.Option(30.0, min=1, help="Measured seconds."),
    warmup: float = typer.Option(3.0, min=0, help="Seconds at the same rate before measuring."),
    postgres: bool = typer.Option(False, "--postgres", help="Use a temporary database on 127.0.0.1:5432."),
    limit: int = typer.Option(100, min=1, max=500, help="Page size of each GET /api/v1/scans."),
    out: Path | None = typer.Option(None, help="Also write the JSON here."),
    seed: int = typer.Option(0),
) -> None:
    """Measure GET /api/v1/scans latency (p99 target < 50 ms at 100 req/s with 10,000 scans)."""
    from backend.security import issue_token

    workdir = Path(tempfile.mkdtemp(prefix="sonospine-bench-"))
    secret = uuid.uuid4().hex * 2
    pg_name = None
    if postgres:
        import psycopg

        pg_name = f"sonospine_bench_{uuid.uuid4().hex[:8]}"
        with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{pg_name}"')
        url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{pg_name}"
    else:
        url = f"sqlite:///{workdir / 'bench.db'}"
    server = None
    try:
        typer.echo(f"seeding {scans} scans into {url.split('@')[-1]} ...", err=True)
        seeded = _seed(url, scans, seed)
        port = _free_port()
        env = {
            **os.environ,
            "SONOSPINE_DATABASE_URL": url,
            "SONOSPINE_DATA_DIR": str(workdir),
            "SONOSPINE_SECRET_KEY": secret,
        }
        server = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "from cli.app import main; main()",
                "serve",
                "--no-migrate",
                "--port",
                str(port),
                "--log-level",
                "warning",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
        )
        base = f"http://127.0.0.1:{port}"
        _wait_up(base, server)
        role = __import__("backend.db.tables", fromlist=["Role"]).Role.clinician
        token = issue_token(seeded.user_id, role, secret, 3600, session_id=seeded.session_id)
        path = f"/api/v1/scans?limit={limit}"
        n_warm, n_total = int(warmup * rate), int((warmup + duration) * rate)
        cpu_before = _cpu_s(server.pid)
        with typer.progressbar(length=n_total, label=f"GET {path} at {rate:g}/s", file=sys.stderr) as bar:
            samples = asyncio.run(_load("127.0.0.1", port, path, token, rate, n_total, bar))
        server_cpu_ms_per_request = 1e3 * (_cpu_s(server.pid) - cpu_before) / n_total
        samples.sort(key=lambda s: s.scheduled_s)
        measured = samples[n_warm:]
        ok = [s for s in measured if s.status == 200]
        span = max(s.done_s for s in measured) - min(s.sent_s for s in measured)
        result = {
            "endpoint": "GET /api/v1/scans",
            "page_size": limit,
            "scans_in_db": scans,
            "database": "postgresql" if postgres else "sqlite",
            "rate_per_s": rate,
            "duration_s": duration,
            "requests": len(measured),
            "errors": len(measured) - len(ok),
            "achieved_rate_per_s": round(len(measured) / span, 1) if span > 0 else None,
            "latency_ms": _percentiles([1e3 * (s.done_s - s.sent_s) for s in ok]),
            "latency_from_schedule_ms": _percentiles([1e3 * (s.done_s - s.scheduled_s) for s in ok]),
            "target_p99_ms": TARGET_P99_MS,
            "server_cpu_ms_per_request": round(server_cpu_ms_per_request, 2),
            "cpu_count": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
        result["meets_target"] = bool(ok) and result["latency_from_schedule_ms"]["p99"] < TARGET_P99_MS  # type: ignore[index]
        text = json.dumps(result, indent=2)
        typer.echo(text)
        if out is not None:
            out.write_text(text + "\n")
    finally:
        if server is not None:
            server.terminate()
            try:
                server.wait(15)
            except subprocess.TimeoutExpired:
                server.kill()
        if pg_name is not None:
            import psycopg

            with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as conn:
                conn.execute(f'DROP DATABASE IF EXISTS "{pg_name}" WITH (FORCE)')


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc): what the server itself spent, whatever the load."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_up(base: str, server: subprocess.Popen[bytes]) -> None:
    import httpx

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if server.poll() is not None:
            typer.echo(f"error: the server exited with code {server.returncode} before answering", err=True)
            raise typer.Exit(1)
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    typer.echo("error: the server did not answer /api/v1/health within 60 s", err=True)
    raise typer.Exit(1)
