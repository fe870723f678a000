"""End-to-end fixtures: a real ``sonospine serve`` on a temporary SQLite database and Debian's Chromium.

The server is a subprocess on a free loopback port, started once for the session with ``--demo`` (presets, an
approved gains model and the simulated robot, as ``make run`` gives a person) and no user: the first test walks
the first-admin setup. Scans run the board job for a few seconds (``SONOSPINE_WORKER__JOB_PARAMS``).

Chromium: ``/usr/bin/chromium`` (``make browser`` installs it; browser downloads don't work here), headless, a
fresh profile per session. Every page records console errors and uncaught exceptions; a test fails if any
appeared. Screenshots go to ``SONOSPINE_E2E_SCREENSHOTS`` (``docs/console`` to refresh the docs) or a temp dir.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, BrowserContext, ConsoleMessage, Page, Playwright

CHROMIUM = os.environ.get("SONOSPINE_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
SETUP_TOKEN = "e2e-setup-token"
ADMIN = ("admin", "e2e harbour lantern quartz")  # the password policy refuses one containing the user name
# Every scan's board run: long enough to watch and stop, short enough to wait for. The slide must stay on the
# board (its face spans z 0.45–1.05 m, the slide starts at 0.6 m): 20 s at 2 cm/s ends at 1.0 m. (At the default
# 5 cm/s a run this long slides off the top edge, and the arm then flails until it is stopped.)
BOARD_DURATION_S = 20.0
BOARD_SPEED_M_S = 0.02
SERVER_START_TIMEOUT_S = 90.0

pytestmark = pytest.mark.e2e


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def sonospine_command() -> str:
    exe = Path(sys.executable).with_name("sonospine")
    return str(exe) if exe.exists() else shutil.which("sonospine") or "sonospine"


@dataclass
class Server:
    url: str
    data_dir: Path
    log_path: Path
    process: subprocess.Popen[bytes]

    def api(self) -> httpx.Client:
        return httpx.Client(base_url=self.url + "/api/v1", timeout=30.0)

    def admin_token(self) -> str:
        with self.api() as client:
            response = client.post("/auth/token", data={"username": ADMIN[0], "password": ADMIN[1]})
            response.raise_for_status()
            return str(response.json()["access_token"])

    def ensure_admin(self) -> None:
        """The first-admin setup, over the API, for tests run on their own (the setup test does it in the UI)."""
        with self.api() as client:
            if client.get("/setup").json()["needs_admin"]:
                body = {"setup_token": SETUP_TOKEN, "username": ADMIN[0], "password": ADMIN[1]}
                client.post("/setup/admin", json=body).raise_for_status()


def start_server(root: Path, worker_env: dict[str, str]) -> Server:
    """``sonospine serve --demo`` on a fresh SQLite database in ``root``, on a free port; waits until it answers."""
    port = _free_port()
    env = {
        **os.environ,
        "SONOSPINE_DATA_DIR": str(root / "data"),
        "SONOSPINE_DATABASE_URL": f"sqlite:///{root / 'sonospine.db'}",
        "SONOSPINE_SETUP_TOKEN": SETUP_TOKEN,
        "SONOSPINE_SECRET_KEY": "e2e-signing-key-not-for-production-0123456789",
        **worker_env,
    }
    env.pop("SONOSPINE_SETTINGS_FILE", None)  # a developer's settings file must not leak into the test server
    log_path = root / "server.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            [sonospine_command(), "serve", "--port", str(port), "--demo", "--log-level", "warning"],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    server = Server(f"http://127.0.0.1:{port}", root / "data", log_path, process)
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while True:
        if process.poll() is not None:
            pytest.fail(f"sonospine serve exited with {process.returncode}:\n{log_path.read_text()[-3000:]}")
        try:
            if httpx.get(server.url + "/api/v1/health", timeout=2.0).status_code == 200:
                return server
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"sonospine serve did not answer within {SERVER_START_TIMEOUT_S:g} s")
        time.sleep(0.3)


def stop_server(server: Server) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait(timeout=10)


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """The server every test shares; its scans run the board job for ``BOARD_DURATION_S``. The default phantom lies
    on its sim robot's table (``phantom_dir``) for the console's depth image; the board job does not use it."""
    from controller.world.config import DEFAULT_PHANTOM_SPEC
    from models.phantom import build_phantom, load_spec

    root = tmp_path_factory.mktemp("e2e-server")
    build_phantom(load_spec(DEFAULT_PHANTOM_SPEC)).save(root / "phantom")
    params = {"duration_s": BOARD_DURATION_S, "speed_m_s": BOARD_SPEED_M_S, "phantom_dir": str(root / "phantom")}
    worker_env = {"SONOSPINE_WORKER__SCAN_JOB": "board", "SONOSPINE_WORKER__JOB_PARAMS": json.dumps(params)}
    running = start_server(root, worker_env)
    yield running
    stop_server(running)


@pytest.fixture(scope="session")
def browser(playwright_instance: Playwright, tmp_path_factory: pytest.TempPathFactory) -> Iterator[BrowserContext]:
    """One Chromium with a fresh profile; each test opens its own page (own sessionStorage, so own sign-in)."""
    profile = tmp_path_factory.mktemp("chromium-profile")
    _PROFILES.append(profile)
    context = playwright_instance.chromium.launch_persistent_context(
        str(profile),
        executable_path=CHROMIUM,
        args=CHROMIUM_ARGS,
        headless=True,
        viewport={"width": 1280, "height": 900},
        accept_downloads=True,
    )
    _lower_priority(profile)
    yield context
    context.close()


_PROFILES: list[Path] = []


def _lower_priority(profile: Path, niceness: int = 10) -> None:
    """Renice this test's Chromium processes (found by their profile folder): here the browser shares two cores
    with the robot's control worker and the backend that supervises it (heartbeats every 50 ms); on a clinic's
    workstation it is a different machine. Processes it starts later inherit the niceness."""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes()
        except OSError:
            continue
        if str(profile).encode() in cmdline:
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, int(proc.name), niceness)


@dataclass
class ConsoleLog:
    """Errors the page logged. A test that provokes a refusal on purpose names it with ``allow``."""

    errors: list[str] = field(default_factory=list)
    allowed: list[str] = field(default_factory=list)

    def allow(self, text: str) -> None:
        self.allowed.append(text)

    def on_console(self, message: ConsoleMessage) -> None:
        if message.type == "error" and not any(a in message.text for a in self.allowed):
            self.errors.append(f"console.error at {message.location.get('url', '?')}: {message.text}")

    def on_page_error(self, error: Exception) -> None:
        self.errors.append(f"uncaught exception: {error}")


@pytest.fixture
def console_log() -> ConsoleLog:
    return ConsoleLog()


@pytest.fixture
def page(browser: BrowserContext, console_log: ConsoleLog, server: Server) -> Iterator[Page]:
    """A fresh tab; after the test, no console error or uncaught exception may have occurred in it."""
    tab = browser.new_page()
    tab.goto(server.url + "/static/favicon.svg")  # the server's site: the renderer every page of the test uses
    _lower_priority(_PROFILES[-1])  # that renderer too (Chromium starts it at its own priority)
    tab.on("console", console_log.on_console)
    tab.on("pageerror", console_log.on_page_error)
    tab.set_default_timeout(15_000)
    yield tab
    tab.close()
    assert not console_log.errors, "the browser reported errors:\n" + "\n".join(console_log.errors)


@pytest.fixture(scope="session")
def screenshot_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    configured = os.environ.get("SONOSPINE_E2E_SCREENSHOTS")
    path = Path(configured) if configured else tmp_path_factory.mktemp("screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture
def shoot(page: Page, screenshot_dir: Path):  # type: ignore[no-untyped-def]
    def take(name: str, full_page: bool = True) -> Path:
        path = screenshot_dir / f"{name}.png"
        page.screenshot(path=str(path), full_page=full_page)
        return path

    return take


def sign_in(page: Page, server: Server, username: str = ADMIN[0], password: str = ADMIN[1], path: str = "/") -> None:
    server.ensure_admin()
    page.goto(f"{server.url}/login?next={path}")
    page.get_by_label("User name").fill(username)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url(lambda url: "/login" not in url)


__all__ = ["Browser", "Server", "sign_in"]
