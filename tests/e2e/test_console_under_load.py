"""The console's scan flow on a busy machine: the same outcomes as on a quiet one, under ``stress-ng --cpu 4``.

A user's laptop or a hospital PC runs other work; the console, the backend, the worker, its 3D scene and the
browser all share this 2-core machine with four CPU hogs (``tests.load.cpu_load``). The flow is the one a person
follows: start from the console, watch the live view, press Stop, then start again and let a scan run to its end.
What must hold is what docs/safety.md promises — a Stop ends ``done`` without latching the robot (the next Start
works), and a scan nobody stops is not stopped by the machine being busy (no safety event, completed).
"""

from __future__ import annotations

import pytest
from playwright.sync_api import Page, expect

from tests.e2e.conftest import Server, sign_in
from tests.e2e.test_console import _ensure_patient, _start_scan, _wait_live
from tests.load import cpu_load

pytestmark = pytest.mark.e2e


def _scan(server: Server, scan_id: int) -> dict:  # type: ignore[type-arg]
    with server.api() as api:
        response = api.get(f"/scans/{scan_id}", headers={"Authorization": f"Bearer {server.admin_token()}"})
        response.raise_for_status()
        return response.json()  # type: ignore[no-any-return]


def _safety_events(scan: dict) -> list[str]:  # type: ignore[type-arg]
    return [e["message"] for e in scan["events"] if e["kind"] in ("safety", "error")]


def test_under_load_stop_ends_the_scan_unlatched_and_the_next_scan_runs_to_its_end(page: Page, server: Server) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    with cpu_load():
        stopped_id = _start_scan(page, server, patient_id)
        _wait_live(page, "window.sonospineLive.received > 30", timeout_s=120.0)
        page.get_by_role("button", name="Stop scan").click()
        expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=60_000)
        stopped = _scan(server, stopped_id)
        assert stopped["state"] == "done", stopped["events"]
        assert not _safety_events(stopped), _safety_events(stopped)
        assert stopped["report"]["completed"] is False  # stopped before the board run's end

        # Nothing latched: the console lets the next scan start, and the busy machine does not stop it.
        finished_id = _start_scan(page, server, patient_id)
        expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=180_000)
        finished = _scan(server, finished_id)
    assert finished["state"] == "done", finished["events"]
    assert not _safety_events(finished), _safety_events(finished)
    assert finished["report"]["completed"] is True
