"""The result page's statement of what a stopped scan's result rests on (``completenessBanner`` in
frontend/static/js/pages/scan-result.js), rendered by Debian's Chromium from the static files alone: a partial
result names the share of the planned sweep, the levels it reached and why it stopped; a scan that made no
result, or whose worker left no report, says why — never that the job "measures no curvature"."""

from __future__ import annotations

import functools
import http.server
import os
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("SONOSPINE_CHROMIUM", "/usr/bin/chromium")  # as tests/e2e: Debian's chromium
STATIC = Path(__file__).resolve().parents[2] / "frontend" / "static"
PARTIAL = {
    "status": "partial",
    "reason": "the scan stopped after 285 of 500 mm: stop pressed",
    "planned_mm": 500.0,
    "swept_mm": 285.0,
    "share": 0.57,
    "levels_planned": ["T10", "T11", "T12", "L1", "L2", "L3"],
    "levels_swept": ["L1", "L2", "L3"],
}


@pytest.fixture(scope="module")
def static_url() -> Iterator[str]:
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(STATIC))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def banner(static_url: str, playwright_instance: Any) -> Iterator[Any]:
    """``banner(scan, report)``: the banner's id and text (None when the page shows none)."""
    browser = playwright_instance.chromium.launch(
        executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"], headless=True
    )
    try:
        page = browser.new_page()
        page.goto(f"{static_url}/css/console.css")  # any page of the origin, so that the modules load from it

        def render(scan: dict[str, Any], report: dict[str, Any] | None) -> tuple[str, str] | None:
            return page.evaluate(
                """async ([scan, report]) => {
                    const { completenessBanner } = await import("/js/pages/scan-result.js");
                    const el = completenessBanner(scan, report);
                    return el ? [el.id, el.textContent] : null;
                }""",
                [scan, report],
            )

        yield render
    finally:
        browser.close()


SCAN = {"job": "scan", "state": "aborted", "abort_reason": "stop pressed"}


def test_a_partial_result_names_its_share_levels_and_reason(banner: Any) -> None:
    found = banner(SCAN, {"schema": "sonospine.report/1", "completeness": PARTIAL})
    assert found is not None
    element_id, text = found
    assert element_id == "partial-result" and text.startswith("PARTIAL RESULT")
    assert "57 % of the planned sweep (285 of 500 mm)" in text
    assert "levels reached L1–L3 of T10, T11, T12, L1, L2, L3 (estimated from the marks)" in text
    assert "stop pressed" in text


def test_no_result_says_why_and_a_complete_scan_has_no_banner(banner: Any) -> None:
    none = {**PARTIAL, "status": "none", "reason": "too few frames to reconstruct (4; at least 11)"}
    element_id, text = banner(SCAN, {"schema": "sonospine.report/1", "completeness": none})
    assert element_id == "no-result" and "No result could be made — too few frames" in text
    complete = {**PARTIAL, "status": "complete", "share": 1.0, "reason": None}
    assert banner({**SCAN, "state": "done"}, {"schema": "sonospine.report/1", "completeness": complete}) is None
    assert banner({**SCAN, "state": "done"}, {"schema": "sonospine.report/1"}) is None  # an older report


def test_a_scan_whose_worker_left_no_report_says_so_with_the_reason(banner: Any) -> None:
    killed = {**SCAN, "abort_reason": "worker killed by SIGKILL"}
    element_id, text = banner(killed, None)
    assert element_id == "no-result" and "the scan ended without a report (worker killed by SIGKILL)" in text
    assert "measures no curvature" not in text
    assert banner({**killed, "job": "board"}, None) is None  # a job that measures no curvature says so elsewhere
