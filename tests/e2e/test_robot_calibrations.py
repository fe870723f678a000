"""The Robots page shows the calibration each robot's scans use now (version, method, date, lag and spacing)."""

from __future__ import annotations

from playwright.sync_api import Page, expect

from controller.sensing.calibration import ProbeCalibration
from tests.e2e.conftest import Server, sign_in


def test_the_robots_page_shows_the_current_calibration(page: Page, server: Server) -> None:
    server.ensure_admin()
    headers = {"Authorization": f"Bearer {server.admin_token()}"}
    with server.api() as api:  # a robot of its own: the shared sim-1 keeps its nominal calibration for other tests
        robot = api.post("/robots", json={"name": "bay-cal", "kind": "sim"}, headers=headers)
        assert robot.status_code == 201, robot.text
        for lag_s in (0.07, 0.085):
            document = ProbeCalibration("bay-cal", "L12-5", lag_s=lag_s, method="wiggle over L4").to_json()
            submitted = api.post(f"/robots/{robot.json()['id']}/calibrations", json=document, headers=headers)
            assert submitted.status_code == 201, submitted.text
    sign_in(page, server, path="/robots")
    section = page.get_by_role("region", name="Calibrations in use")
    row = section.get_by_role("row").filter(has_text="bay-cal")
    expect(row).to_contain_text("v2")
    expect(row).to_contain_text("wiggle over L4")
    expect(row).to_contain_text("lag 85.0 ms")
    expect(row).to_contain_text("0.1250 × 0.1250 mm/px")
