"""``sonospine bench login-flood``: what a flood of wrong sign-ins does to the rest of the server.

A real server (``sonospine serve`` in its own process, SQLite, 1,000 scans) runs a scan (the test job that holds
still, paced in real time and watched by the backend's 50 ms heartbeat) while ``GET /api/v1/scans`` is sent at a
fixed rate (open loop, as ``bench api``). Three phases of equal length: quiet, then waves of 160 parallel wrong
sign-ins from one address, one wave a second (from a process of its own), then the same from 160 addresses
(``X-Forwarded-For``, which uvicorn trusts from loopback: the worst case, past the per-address throttle, where
only the bounded hashing pool stands between the flood and the CPU). Prints JSON: the list's latency in each
phase against the quiet one (same process, same run), what the flood got back, and whether the scan is still
running at the end (a starved backend would have missed its heartbeat and stopped it).
"""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter
from pathlib import Path
from typing import Any

import typer

from cli.bench_api import _cpu_s, _free_port, _load, _percentiles, _seed, _wait_up

bench = typer.Typer()

FLOOD_CLIENTS = 160
# The loosest settings allow: no throttle to speak of, 8 hashes at once, 256 waiting.
UNBOUNDED = {
    "SONOSPINE_AUTH__LOGIN_ATTEMPTS_PER_SOURCE": "10000",
    "SONOSPINE_AUTH__LOGIN_FAILURES_PER_ACCOUNT": "100",
    "SONOSPINE_AUTH__LOCKOUT_AFTER_FAILURES": "1000",
    "SONOSPINE_AUTH__HASH_CONCURRENCY": "8",
    "SONOSPINE_AUTH__HASH_QUEUE": "256",
}


async def _flood(base: str, clients: int, seconds: float, spread_sources: bool) -> Counter[int]:
    """Waves of ``clients`` parallel wrong sign-ins, one wave a second (open loop), for ``seconds``."""
    import httpx

    statuses: Counter[int] = Counter()
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=base, limits=limits, timeout=60.0) as client:

        async def one(i: int, wave: int) -> None:
            headers = {"X-Forwarded-For": f"10.9.{i // 250}.{i % 250 + 1}"} if spread_sources else {}
            try:
                response = await client.post(
                    "/api/v1/auth/token",
                    data={"username": f"nurse{(i + wave) % 40}", "password": f"wrong guess {wave}"},
                    headers=headers,
                )
                statuses[response.status_code] += 1
            except httpx.HTTPError:
                statuses[0] += 1

        t0 = time.perf_counter()
        tasks: list[asyncio.Task[None]] = []
        for wave in range(int(seconds)):
            await asyncio.sleep(max(0.0, t0 + wave - time.perf_counter()))
            tasks += [asyncio.create_task(one(i, wave)) for i in range(clients)]
        await asyncio.gather(*tasks)
    return statuses


def _flood_process(base: str, seconds: float, spread_sources: bool) -> subprocess.Popen[bytes]:
    """The flood in its own process, so that its client work does not delay the measured list requests."""
    code = (
        "import asyncio, json, sys; from cli.bench_auth import _flood; "
        f"print(json.dumps(asyncio.run(_flood({base!r}, {FLOOD_CLIENTS}, {seconds}, {spread_sources}))))"
    )
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)


async def _phase(port: int, token: str, rate: float, seconds: float, flood: str | None) -> dict[str, Any]:
    n = int(rate * seconds)

    class _Quiet:
        def update(self, _: int) -> None:
            pass

    flooding = None
    if flood is not None:
        flooding = _flood_process(f"http://127.0.0.1:{port}", seconds, spread_sources=flood == "spread")
    samples = await _load("127.0.0.1", port, "/api/v1/scans?limit=100", token, rate, n, _Quiet())
    statuses: dict[str, int] = {}
    if flooding is not None:
        try:
            output, _ = flooding.communicate(timeout=60 + 10 * seconds)
            statuses = json.loads(output.decode().strip().splitlines()[-1])
        except (subprocess.TimeoutExpired, json.JSONDecodeError, IndexError):
            flooding.kill()  # a machine too loaded to finish the waves: say so rather than hang
            flooding.wait()
            statuses = {"unfinished": 1}
    ok = [s for s in samples if s.status == 200]
    return {
        "flood": flood or "none",
        "list_requests": len(samples),
        "list_errors": len(samples) - len(ok),
        "list_latency_from_schedule_ms": _percentiles([1e3 * (s.done_s - s.scheduled_s) for s in ok]),
        "flood_responses": dict(sorted(statuses.items())),  # status -> count
    }


@bench.command("login-flood")
def bench_login_flood(
    seconds: float = typer.Option(15.0, min=2, help="Length of each phase."),
    rate: float = typer.Option(20.0, min=1, help="GET /api/v1/scans per second during every phase."),
    unbounded: bool = typer.Option(
        False, "--unbounded", help="Loosen the throttle and the hashing bound to their maxima (for contrast)."
    ),
    out: Path | None = typer.Option(None, help="Also write the JSON here."),
) -> None:
    """GET /scans latency and a running scan's fate under 160 parallel wrong sign-ins, against a quiet baseline."""
    import httpx

    from backend.db.tables import Role
    from backend.security import issue_token

    workdir = Path(tempfile.mkdtemp(prefix="sonospine-bench-flood-"))
    secret = uuid.uuid4().hex * 2
    url = f"sqlite:///{workdir / 'bench.db'}"
    seeded = _seed(url, 1000, 0)
    port = _free_port()
    env = {
        **os.environ,
        "SONOSPINE_DATABASE_URL": url,
        "SONOSPINE_DATA_DIR": str(workdir),
        "SONOSPINE_SECRET_KEY": secret,
        "SONOSPINE_WORKER__SCAN_JOB": "hold",
        "SONOSPINE_WORKER__JOB_PARAMS": json.dumps({"ticks": 10_000_000}),
        **(UNBOUNDED if unbounded else {}),
    }
    command = [sys.executable, "-c", "from cli.app import main; main()", "serve", "--no-migrate", "--port", str(port)]
    server = subprocess.Popen([*command, "--log-level", "warning"], env=env, stdout=subprocess.DEVNULL)
    try:
        base = f"http://127.0.0.1:{port}"
        _wait_up(base, server)
        token = issue_token(seeded.user_id, Role.clinician, secret, 3600, session_id=seeded.session_id)
        api = httpx.Client(base_url=base + "/api/v1", headers={"Authorization": f"Bearer {token}"}, timeout=30)
        body = {"patient_id": seeded.patient_id, "robot_id": seeded.robot_id, "target_force_n": 10.0}
        scan_id = api.post("/scans", json=body).raise_for_status().json()["id"]
        api.post(f"/scans/{scan_id}/start").raise_for_status()
        time.sleep(3.0)  # the worker's start-up
        cpu_before = _cpu_s(server.pid)
        phases = [asyncio.run(_phase(port, token, rate, seconds, flood)) for flood in (None, "one-source", "spread")]
        server_cpu_s = _cpu_s(server.pid) - cpu_before
        scan = api.get(f"/scans/{scan_id}").json()
        quiet = phases[0]["list_latency_from_schedule_ms"].get("p50") or float("nan")
        for phase in phases:
            p50 = phase["list_latency_from_schedule_ms"].get("p50")
            phase["p50_vs_quiet"] = round(p50 / quiet, 2) if p50 else None
        result = {
            "settings": "unbounded" if unbounded else "defaults",
            "flood_clients": FLOOD_CLIENTS,
            "phase_s": seconds,
            "list_rate_per_s": rate,
            "phases": phases,
            "scan_state_after": scan["state"],
            "scan_abort_reason": scan.get("abort_reason"),
            "server_cpu_s": round(server_cpu_s, 1),
            "wall_s": round(3 * seconds, 1),
            "cpu_count": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
        api.post(f"/scans/{scan_id}/stop")
        text = json.dumps(result, indent=2)
        typer.echo(text)
        if out is not None:
            out.write_text(text + "\n")
    finally:
        server.terminate()
        try:
            server.wait(15)
        except subprocess.TimeoutExpired:
            server.kill()
