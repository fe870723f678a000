"""``sonospine bench soak``: N console scans back to back through the HTTP API, on a machine made busy on purpose.

A real server (``sonospine serve`` in its own process, a fresh data folder, SQLite unless ``--database-url``)
runs the console's quick scan job (the paper's board experiment in a real worker: PyBullet, QP) N times, one
after the other, while ``stress-ng`` keeps ``--cpu`` hogs busy. Nobody presses Stop, so every stop is spurious.
Each count is taken from reality, not from the server's own account:

- done / aborted (with the reasons) and spurious stops: from the API (state, abort reason, report, events);
- lost artifacts: the database's artifact rows against the files in each scan's folder (``cli.soak_checks``);
- leaked processes: the server's process tree read from ``/proc`` while each scan runs (``cli.processes``);
  whatever appeared for a scan must be gone a few seconds after it ends, and everything the server ever ran
  must be gone after it exits (SIGTERM);
- tick deadline misses: the worker loop's own count (``overruns``: ticks that fell more than a tick behind
  real time), which it reports with its end.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import typer

from cli.processes import ProcessInfo, descendants, read_process, still_alive

bench = typer.Typer()

FINAL_STATES = ("done", "aborted")
POLL_S = 0.25
TOKEN_TTL_S = 24 * 3600
TARGET_FORCE_N = 12.0  # the board experiment's force in the console's tests


@dataclass(frozen=True)
class SoakConfig:
    scans: int
    cpu_hogs: int
    duration_s: float  # the board slide's length in the job's own time
    database_url: str | None
    scan_timeout_s: float
    grace_s: float  # how long a scan's processes get to end after the scan has ended


@dataclass(frozen=True)
class LeakedProcess:
    pid: int
    command: str
    after: str  # "scan <id>" or "server exit"


@dataclass
class ScanOutcome:
    scan_id: int
    state: str
    abort_reason: str | None
    spurious_stop: str | None  # why this scan stopped though nobody asked (None: it did not)
    safety_notices: list[str]
    ticks: int | None
    deadline_misses: int | None  # the worker loop's overruns
    wall_s: float
    lost_artifacts: list[str] = field(default_factory=list)
    leaked: list[LeakedProcess] = field(default_factory=list)
    acknowledged_latch: bool = False  # the robot was latched after it and the bench released it to go on
    processes_seen: list[str] = field(default_factory=list)  # what ran for this scan (workers, pulses, children)


@dataclass
class SoakReport:
    config: SoakConfig
    database: str
    outcomes: list[ScanOutcome]
    leaked_after_exit: list[LeakedProcess]
    server_exit_code: int | None
    wall_s: float
    load_average_1min: tuple[float, float]  # before, after
    cpu_count: int | None

    def summary(self) -> dict[str, Any]:
        done = [o for o in self.outcomes if o.state == "done" and o.spurious_stop is None]
        misses = [o.deadline_misses for o in self.outcomes if o.deadline_misses is not None]
        ticks = [o.ticks for o in self.outcomes if o.ticks is not None]
        leaked = sum(len(o.leaked) for o in self.outcomes) + len(self.leaked_after_exit)
        summary = {
            "scans": len(self.outcomes),
            "done": len(done),
            "aborted": [{"scan_id": o.scan_id, "reason": o.abort_reason} for o in self.outcomes if o.state != "done"],
            "spurious_stops": [
                {"scan_id": o.scan_id, "reason": o.spurious_stop} for o in self.outcomes if o.spurious_stop
            ],
            "lost_artifacts": sum(len(o.lost_artifacts) for o in self.outcomes),
            "leaked_processes": leaked,
            "deadline_misses": sum(misses) if misses else None,
            "ticks": sum(ticks) if ticks else None,
        }
        summary["meets_target"] = (
            summary["done"] == self.config.scans
            and not summary["spurious_stops"]
            and summary["lost_artifacts"] == 0
            and leaked == 0
        )
        return summary

    def to_json(self) -> dict[str, Any]:
        return {
            "benchmark": "soak",
            "config": asdict(self.config),
            "database": self.database,
            "summary": self.summary(),
            "scans": [asdict(o) for o in self.outcomes],
            "leaked_after_server_exit": [asdict(p) for p in self.leaked_after_exit],
            "server_exit_code": self.server_exit_code,
            "wall_s": round(self.wall_s, 1),
            "load_average_1min": {"before": self.load_average_1min[0], "after": self.load_average_1min[1]},
            "cpu_count": self.cpu_count,
        }


# the server ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tokens:
    admin: str
    clinician: str


def seed_users(url: str, secret: str) -> Tokens:
    """Migrate, then add a signed-in admin and clinician (there is no API for the very first users but setup)."""
    from backend.db import migrate
    from backend.db.engine import make_engine, make_session_factory
    from backend.db.tables import Role, User
    from backend.security import hash_password, issue_token
    from backend.services import auth_sessions
    from backend.settings import AuthSettings

    engine = make_engine(url)
    migrate.upgrade(engine)
    tag = uuid.uuid4().hex[:8]
    tokens = {}
    try:
        with make_session_factory(engine)() as db:
            for role in (Role.admin, Role.clinician):
                user = User(
                    username=f"soak-{role.value}-{tag}", role=role, password_hash=hash_password(uuid.uuid4().hex)
                )
                db.add(user)
                db.flush()
                issued = auth_sessions.start(db, user, "bench soak", AuthSettings())
                tokens[role] = issue_token(user.id, role, secret, TOKEN_TTL_S, session_id=issued.session_id)
            db.commit()
    finally:
        engine.dispose()
    return Tokens(tokens[Role.admin], tokens[Role.clinician])


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(
    url: str, workdir: Path, secret: str, scan_job: str, job_params: dict[str, Any]
) -> tuple[subprocess.Popen[bytes], str]:
    """``sonospine serve`` in a process of its own on ``url``, data in ``workdir/data``, answering; and its base URL."""
    port = _free_port()
    env = {
        **os.environ,
        "SONOSPINE_DATABASE_URL": url,
        "SONOSPINE_DATA_DIR": str(workdir / "data"),
        "SONOSPINE_SECRET_KEY": secret,
        "SONOSPINE_WORKER__SCAN_JOB": scan_job,
        "SONOSPINE_WORKER__JOB_PARAMS": json.dumps(job_params),
    }
    command = [sys.executable, "-c", "from cli.app import main; main()", "serve", "--no-migrate"]
    command += ["--port", str(port), "--log-level", "warning"]
    with (workdir / "serve.log").open("ab") as log:
        server = subprocess.Popen(command, env=env, stdout=log, stderr=log, stdin=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    _wait_up(base, server, workdir / "serve.log")
    return server, base


def _wait_up(base: str, server: subprocess.Popen[bytes], log: Path) -> None:
    import httpx

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise SoakError(f"the server exited with code {server.returncode} before answering; see {log}")
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=2.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise SoakError(f"the server did not answer /api/v1/health within 120 s; see {log}")


class SoakError(RuntimeError):
    pass


class ProcessWatch:
    """Everything seen running below the server, by pid and start time."""

    def __init__(self, server_pid: int) -> None:
        self.server_pid = server_pid
        self.seen: dict[tuple[int, int], ProcessInfo] = {}

    def poll(self) -> list[ProcessInfo]:
        now = descendants(self.server_pid)
        for p in now:
            self.seen.setdefault(p.key, p)
        return now

    def sessions(self, processes: list[ProcessInfo]) -> set[int]:
        """Sessions of their own the server's children started (workers, pulses, the scene), not the server's."""
        server = read_process(self.server_pid)
        own = {server.sid} if server is not None else set()
        return {p.sid for p in processes if p.sid not in own and p.sid != os.getsid(0)}


def _wait_gone(known: list[ProcessInfo], sessions: set[int], grace_s: float) -> list[ProcessInfo]:
    deadline = time.monotonic() + grace_s
    while True:
        alive = still_alive(known, sessions)
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


# one scan -----------------------------------------------------------------------------------------------------


class Console:
    """The API as the console uses it (httpx, bearer tokens)."""

    def __init__(self, base: str, tokens: Tokens) -> None:
        import httpx

        self.clinician = httpx.Client(
            base_url=f"{base}/api/v1", headers={"Authorization": f"Bearer {tokens.clinician}"}, timeout=30
        )
        self.admin = httpx.Client(
            base_url=f"{base}/api/v1", headers={"Authorization": f"Bearer {tokens.admin}"}, timeout=30
        )

    def close(self) -> None:
        self.clinician.close()
        self.admin.close()

    def setup(self) -> tuple[int, int]:
        """A patient and a simulated robot of this run's own (names unique in a shared database)."""
        tag = uuid.uuid4().hex[:8]
        patient = self.admin.post(
            "/patients",
            json={
                "mrn": f"SOAK-{tag}",
                "family_name": "Soak",
                "given_name": "Pat",
                "birth_date": "2009-04-12",
                "sex": "female",
                "height_cm": 160.0,
                "weight_kg": 52.0,
            },
        )
        robot = self.admin.post("/robots", json={"name": f"sim-soak-{tag}", "kind": "sim"})
        for response in (patient, robot):
            if response.status_code != 201:
                raise SoakError(f"setting up {response.request.url.path}: {response.status_code} {response.text}")
        return int(patient.json()["id"]), int(robot.json()["id"])

    def scan(self, scan_id: int) -> dict[str, Any]:
        response = self.clinician.get(f"/scans/{scan_id}")
        if response.status_code != 200:
            raise SoakError(f"GET /scans/{scan_id}: {response.status_code} {response.text}")
        return dict(response.json())


def _spurious_stop(scan: dict[str, Any]) -> str | None:
    """Why the scan stopped though nobody asked, or None. The bench never asks: any abort, any report that says
    the job did not complete, any stop reason, counts."""
    if scan["state"] != "done":
        return scan["abort_reason"] or f"ended {scan['state']}"
    report = scan.get("report") or {}
    if report.get("completed") is False or report.get("stop_reason"):
        return f"report: completed={report.get('completed')}, stop_reason={report.get('stop_reason')}"
    return None


def _loop_stats(scan: dict[str, Any]) -> dict[str, Any]:
    for event in scan["events"]:
        if event["message"] == "worker finished":
            return dict(event["data"].get("loop") or {})
    return {}


def _short(command: str) -> str:
    """``python -m controller.worker --fd 7`` -> ``controller.worker``: what a process is, without its arguments."""
    words = command.split()
    if "-m" in words[:-1]:
        return words[words.index("-m") + 1]
    if "-c" in words[:-1]:
        return " ".join(words[words.index("-c") + 1 :])[:60]
    return words[0] if words else command


def _run_scan(
    console: Console, patient_id: int, robot_id: int, watch: ProcessWatch, config: SoakConfig, on_state: Any
) -> ScanOutcome:
    before = {p.key for p in watch.poll()}
    t0 = time.monotonic()
    created = console.clinician.post(
        "/scans", json={"patient_id": patient_id, "robot_id": robot_id, "target_force_n": TARGET_FORCE_N}
    )
    if created.status_code != 201:
        raise SoakError(f"POST /scans: {created.status_code} {created.text}")
    scan_id = int(created.json()["id"])
    started = console.clinician.post(f"/scans/{scan_id}/start")
    if started.status_code != 200:
        return ScanOutcome(
            scan_id, "refused", f"start: {started.status_code} {started.text}", "start refused", [], None, None, 0.0
        )
    new: dict[tuple[int, int], ProcessInfo] = {}
    deadline = t0 + config.scan_timeout_s
    while True:
        for p in watch.poll():
            if p.key not in before:
                new.setdefault(p.key, p)
        scan = console.scan(scan_id)
        on_state(scan_id, scan["state"])
        if scan["state"] in FINAL_STATES:
            break
        if time.monotonic() > deadline:
            console.clinician.post(f"/scans/{scan_id}/stop")  # not a spurious stop: the bench gives up on it
            raise SoakError(f"scan {scan_id} did not end within {config.scan_timeout_s:g} s (state {scan['state']})")
        time.sleep(POLL_S)
    wall_s = time.monotonic() - t0
    spawned = list(new.values())
    leaked = _wait_gone(spawned, watch.sessions(spawned), config.grace_s)
    loop = _loop_stats(scan)
    outcome = ScanOutcome(
        scan_id=scan_id,
        state=scan["state"],
        abort_reason=scan["abort_reason"],
        spurious_stop=_spurious_stop(scan),
        safety_notices=[e["message"] for e in scan["events"] if e["kind"] == "safety"],
        ticks=loop.get("ticks"),
        deadline_misses=loop.get("overruns"),
        wall_s=round(wall_s, 2),
        leaked=[LeakedProcess(p.pid, p.command, f"scan {scan_id}") for p in leaked],
        processes_seen=[_short(p.command) for p in spawned],
    )
    robot = console.clinician.get(f"/robots/{robot_id}").json()
    if robot.get("stop_latched"):  # an abort latches the robot; release it so the next scan can be measured
        outcome.acknowledged_latch = console.clinician.post(f"/robots/{robot_id}/acknowledge").status_code == 200
    return outcome


# the run ------------------------------------------------------------------------------------------------------


def stop_server(server: subprocess.Popen[bytes]) -> int | None:
    server.send_signal(signal.SIGTERM)
    try:
        return server.wait(60)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait(10)
        return None


def run_soak(config: SoakConfig, workdir: Path, progress: Any = None) -> SoakReport:
    """Run the soak and check it; ``progress(done, scan_id, state)`` is told as it goes."""
    from cli.cpu_load import cpu_load
    from cli.soak_checks import find_lost_artifacts, load_artifact_rows

    url = config.database_url or f"sqlite:///{workdir / 'data' / 'sonospine.db'}"
    (workdir / "data").mkdir(parents=True, exist_ok=True)
    secret = uuid.uuid4().hex * 2
    tokens = seed_users(url, secret)
    load_before = round(os.getloadavg()[0], 2)
    t0 = time.monotonic()
    outcomes: list[ScanOutcome] = []
    tell = progress or (lambda *_: None)
    with cpu_load(config.cpu_hogs):
        server, base = start_server(url, workdir, secret, "board", {"duration_s": config.duration_s})
        watch = ProcessWatch(server.pid)
        console = Console(base, tokens)
        try:
            patient_id, robot_id = console.setup()
            for _ in range(config.scans):
                outcome = _run_scan(
                    console, patient_id, robot_id, watch, config, lambda i, s: tell(len(outcomes), i, s)
                )
                outcomes.append(outcome)
                tell(len(outcomes), outcome.scan_id, outcome.state)
        finally:
            console.close()
            watch.poll()
            exit_code = stop_server(server)
        everything = list(watch.seen.values())
        after_exit = _wait_gone(everything, watch.sessions(everything), config.grace_s)
        load_after = round(os.getloadavg()[0], 2)
    store_root = workdir / "data" / "artifacts"
    rows = load_artifact_rows(url, [o.scan_id for o in outcomes])
    for o in outcomes:
        lost = find_lost_artifacts(store_root, store_root / "scans" / str(o.scan_id), rows[o.scan_id])
        o.lost_artifacts = [f"missing: {r}" for r in lost.missing_files]
        o.lost_artifacts += [f"unregistered: {r}" for r in lost.unregistered_files]
    return SoakReport(
        config=config,
        database=url.split("://", 1)[0].split("+")[0],
        outcomes=outcomes,
        leaked_after_exit=[LeakedProcess(p.pid, p.command, "server exit") for p in after_exit],
        server_exit_code=exit_code,
        wall_s=time.monotonic() - t0,
        load_average_1min=(load_before, load_after),
        cpu_count=os.cpu_count(),
    )


def _print_table(report: SoakReport) -> None:
    from rich.console import Console as RichConsole
    from rich.table import Table

    table = Table(title=f"bench soak: {report.config.scans} scans, stress-ng --cpu {report.config.cpu_hogs}")
    for column in ("scan", "state", "wall s", "ticks", "deadline misses", "spurious stop", "lost", "leaked"):
        table.add_column(column)
    for o in report.outcomes:
        table.add_row(
            str(o.scan_id),
            o.state,
            f"{o.wall_s:.1f}",
            str(o.ticks),
            str(o.deadline_misses),
            o.spurious_stop or "",
            str(len(o.lost_artifacts)),
            str(len(o.leaked)),
        )
    out = RichConsole()
    out.print(table)
    s = report.summary()
    out.print(
        f"done {s['done']}/{s['scans']}, spurious stops {len(s['spurious_stops'])}, lost artifacts "
        f"{s['lost_artifacts']}, leaked processes {s['leaked_processes']} (after the server's exit: "
        f"{len(report.leaked_after_exit)}), deadline misses {s['deadline_misses']} of {s['ticks']} ticks; load average "
        f"{report.load_average_1min[0]} → {report.load_average_1min[1]} on {report.cpu_count} CPUs; "
        f"meets target: {s['meets_target']}"
    )
    for item in s["aborted"]:
        out.print(f"  scan {item['scan_id']} aborted: {item['reason']}")
    for p in [leak for o in report.outcomes for leak in o.leaked] + report.leaked_after_exit:
        out.print(f"  leaked after {p.after}: pid {p.pid} {p.command[:100]}")


@bench.command("soak")
def bench_soak(
    scans: int = typer.Option(10, min=1, max=1000, help="Scans to run, one after the other."),
    cpu: int = typer.Option(4, min=0, max=64, help="stress-ng CPU hogs during the run (0: no load)."),
    duration_s: float = typer.Option(4.0, min=0.5, max=60.0, help="Length of each scan's board slide [s]."),
    database_url: str | None = typer.Option(None, help="Database to use (e.g. PostgreSQL); default: a new SQLite."),
    scan_timeout_s: float = typer.Option(600.0, min=10, help="A scan not ended after this long fails the run."),
    grace_s: float = typer.Option(5.0, min=0, max=60, help="Time a scan's processes get to end after it ended."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of the table."),
    out: Path | None = typer.Option(None, help="Also write the JSON here."),
    workdir: Path | None = typer.Option(None, help="Folder for the server's data (default: a new temporary one)."),
) -> None:
    """Soak: N scans through the API under stress-ng load; done/aborted, spurious stops, lost artifacts, leaked
    processes, tick deadline misses (target under --cpu 4: 10/10 done, 0, 0, 0)."""
    from cli.cpu_load import LoadUnavailable
    from cli.progress import progress_bar

    config = SoakConfig(scans, cpu, duration_s, database_url, scan_timeout_s, grace_s)
    if workdir is None:
        workdir = Path(tempfile.mkdtemp(prefix="sonospine-soak-"))  # kept: the scans' files, serve.log
    elif workdir.exists() and any(workdir.iterdir()):
        typer.echo(f"error: --workdir {workdir} is not empty; allowed: a new or empty folder", err=True)
        raise typer.Exit(2)
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    try:
        with progress_bar() as bar:
            task = bar.add_task(f"soak, stress-ng --cpu {cpu}", total=scans)

            def tell(done: int, scan_id: int, state: str) -> None:
                bar.update(task, completed=done, description=f"scan {scan_id}: {state}")

            report = run_soak(config, workdir, tell)
    except (SoakError, LoadUnavailable) as e:
        typer.echo(f"error: {e} (work folder {workdir})", err=True)
        raise typer.Exit(1) from None
    body = {**report.to_json(), "started_at": started, "workdir": str(workdir)}
    text = json.dumps(body, indent=2)
    if as_json:
        typer.echo(text)
    else:
        _print_table(report)
    if out is not None:
        out.write_text(text + "\n")
