"""The console in a real browser against a real server, in the order a new installation is used.

First start (setup of the first admin), a patient, a scan started from the checklist-gated form and watched
live (the force plot moves; Stop ends it), a short scan run to its end and its result page with the downloads,
teach mode (demonstrations recorded in simulation, a gain model fitted; its fitter may not approve it), the technician
pages, and accessibility checks on every page. Each test fails if the browser logged an error.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import FrameLocator, Locator, Page, expect

from tests.e2e.conftest import (
    ADMIN,
    SETUP_TOKEN,
    ConsoleLog,
    Server,
    sign_in,
    sonospine_command,
    start_server,
    stop_server,
)

pytestmark = pytest.mark.e2e

Shoot = Callable[..., Path]
PATIENT = {
    "mrn": "E2E-0001",
    "family": "Lovelace",
    "given": "Ada",
    "birth": "2010-12-10",
    "height": "158",
    "weight": "50.5",
}
LIVE_RATE_MIN_HZ = 20.0
PHANTOM_SPEC = Path(__file__).with_name("phantom.json")


def _patient_id(server: Server, mrn: str = PATIENT["mrn"]) -> int:
    with server.api() as api:
        headers = {"Authorization": f"Bearer {server.admin_token()}"}
        items = api.get("/patients", params={"q": mrn}, headers=headers).json()["items"]
    assert items, f"patient {mrn} was not created"
    return int(items[0]["id"])


def _ensure_patient(page: Page, server: Server) -> int:
    server.ensure_admin()
    with server.api() as api:
        headers = {"Authorization": f"Bearer {server.admin_token()}"}
        if not api.get("/patients", params={"q": PATIENT["mrn"]}, headers=headers).json()["items"]:
            body = {
                "mrn": PATIENT["mrn"],
                "family_name": PATIENT["family"],
                "given_name": PATIENT["given"],
                "birth_date": PATIENT["birth"],
                "sex": "female",
                "height_cm": float(PATIENT["height"]),
                "weight_kg": float(PATIENT["weight"]),
            }
            api.post("/patients", json=body, headers=headers).raise_for_status()
    return _patient_id(server)


def _fill_checklist(page: Page) -> None:
    for name in ("gel", "positioned", "estop"):
        page.get_by_role(
            "checkbox",
            name=re.compile({"gel": "gel", "positioned": "positioned", "estop": "emergency stop"}[name], re.I),
        ).check()


def _choose_robot(page: Page, name: str) -> None:
    """Pick the robot by name: the form proposes the first idle one, which depends on what other tests created."""
    select = page.get_by_label("Robot", exact=True)
    option = select.locator("option", has_text=re.compile(rf"^{re.escape(name)} \("))
    expect(option).to_have_count(1)  # the form fills its robots in once the page has fetched them
    select.select_option(value=option.get_attribute("value"))


def _start_scan(page: Page, server: Server, patient_id: int) -> int:
    page.goto(f"{server.url}/scans/new?patient={patient_id}")
    _choose_robot(page, "sim-1")
    _fill_checklist(page)
    page.get_by_role("button", name="Start scan").click()
    page.wait_for_url(re.compile(r"/scans/\d+/live$"))
    return int(re.search(r"/scans/(\d+)/live", page.url).group(1))  # type: ignore[union-attr]


SCENE_ACTION_MS = 60_000


def _live(page: Page) -> dict[str, Any]:
    return page.evaluate("() => ({...window.sonospineLive, renders: undefined})")  # type: ignore[no-any-return]


def _wait_live(page: Page, condition: str, timeout_s: float = 60.0) -> None:
    page.wait_for_function(f"() => window.sonospineLive && ({condition})", timeout=timeout_s * 1000)


def _scene_of(page: Page, scan_id: int) -> FrameLocator:
    """The 3D scene's frame once it has drawn and names ``scan_id``; viser's headless-only note closed."""
    scene = page.frame_locator("#scene")
    expect(scene.locator("canvas").first).to_be_visible(timeout=30_000)
    expect(scene.get_by_text(f"Scan {scan_id}")).to_be_visible(timeout=30_000)
    _close_webgl_notice(scene)
    return scene


def _click_in_scene(button: Locator) -> None:
    """A click on a control in the scene's frame, as the DOM event its handler receives. A pointer click waits for
    the frame's renderer to acknowledge the input, and a frame drawing WebGL in software on a busy machine can
    delay that past any timeout; the button under test is the same."""
    button.dispatch_event("click", timeout=SCENE_ACTION_MS)


def _close_webgl_notice(scene: FrameLocator) -> None:
    notice = scene.locator(".mantine-Notification-closeButton")  # viser's "software WebGL" note, headless only
    if notice.count():
        _click_in_scene(notice.first)


# -- first start ---------------------------------------------------------------------------------------------------


def test_first_start_creates_the_admin_then_signs_in(page: Page, server: Server, shoot: Shoot) -> None:
    page.goto(server.url + "/")
    page.wait_for_url("**/setup")  # no users: the console leads to the first-admin setup, no default password
    expect(page.get_by_role("heading", name="Set up SonoSpine")).to_be_visible()
    page.get_by_label("Setup token").fill(SETUP_TOKEN)
    page.get_by_label("User name").fill(ADMIN[0])
    page.get_by_label("Full name").fill("Grace Admin")
    page.get_by_label("Password", exact=True).fill(ADMIN[1])
    page.get_by_label("Repeat password").fill("something else entirely")
    page.get_by_role("button", name="Create administrator").click()
    expect(page.get_by_text("The two passwords differ")).to_be_visible()  # checked before anything is sent
    shoot("setup")
    page.get_by_label("Repeat password").fill(ADMIN[1])
    page.get_by_role("button", name="Create administrator").click()
    page.wait_for_url("**/patients")
    expect(page.get_by_text("Grace Admin (admin)")).to_be_visible()

    page.get_by_role("button", name="Sign out").click()
    page.wait_for_url("**/login")
    shoot("login")
    page.get_by_label("User name").fill(ADMIN[0])
    page.get_by_label("Password").fill(ADMIN[1])
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url("**/patients")


# -- clinician -------------------------------------------------------------------------------------------------------


def test_create_a_patient_with_inline_validation(page: Page, server: Server, shoot: Shoot) -> None:
    sign_in(page, server, path="/patients")
    page.get_by_role("link", name="New patient").click()
    page.wait_for_url("**/patients/new")
    page.get_by_label("MRN").fill(PATIENT["mrn"])
    page.get_by_label("Family name").fill(PATIENT["family"])
    page.get_by_label("Given name").fill(PATIENT["given"])
    page.get_by_label("Birth date").fill(PATIENT["birth"])
    page.get_by_label("Height (cm)").fill(PATIENT["height"])
    page.get_by_label("Weight (kg)").fill("0")
    page.get_by_label("Height (cm)").focus()
    expect(page.get_by_text("2–400 kg")).to_be_visible()  # inline, before any request
    expect(page.get_by_label("Weight (kg)")).to_have_attribute("aria-invalid", "true")
    page.get_by_label("Weight (kg)").fill(PATIENT["weight"])
    expect(page.locator("#bmi")).to_have_text("20.2")  # 50.5 kg / (1.58 m)²: derived, never typed
    shoot("patient-new")
    page.get_by_role("button", name="Create patient").click()
    page.wait_for_url(re.compile(r"/patients/\d+$"))
    expect(page.get_by_role("heading", name="Lovelace, Ada")).to_be_visible()
    expect(page.locator("#patient-bmi")).to_have_text("20.2 kg/m²")

    page.get_by_role("link", name="Patients", exact=True).first.click()
    page.get_by_label("Search patients").fill("lovel")
    expect(page.get_by_role("link", name=PATIENT["mrn"])).to_be_visible()
    page.get_by_label("Search patients").fill("nobody-by-this-name")
    expect(page.get_by_text("No patient matches")).to_be_visible()
    page.get_by_label("Search patients").fill("")
    expect(page.get_by_role("link", name="DEMO-0001")).to_be_visible()
    shoot("patients")


def test_new_scan_proposes_the_force_from_the_bmi_and_the_checklist_gates_start(
    page: Page, server: Server, shoot: Shoot
) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    page.get_by_role("link", name="New scan").click()
    page.wait_for_url("**/scans/new?patient=*")
    expect(page.locator("#force-reason")).to_have_text("BMI 20.2 lies in preset 'normal' (18.5–25): 10 N")
    force = page.get_by_label("Target force (N)")
    expect(force).to_have_value("10")
    start = page.get_by_role("button", name="Start scan")
    expect(start).to_be_disabled()
    page.get_by_role("checkbox", name=re.compile("gel", re.I)).check()
    page.get_by_role("checkbox", name=re.compile("positioned", re.I)).check()
    expect(start).to_be_disabled()
    expect(page.locator("#start-why")).to_contain_text("1 of 3 left")
    page.get_by_role("checkbox", name=re.compile("emergency stop", re.I)).check()
    expect(start).to_be_enabled()
    force.fill("40")  # above +50 % of the preset (and above the 30 N ceiling)
    expect(page.get_by_text("Must be within 5.0–15.0 N")).to_be_visible()
    expect(start).to_be_disabled()
    force.fill("12")
    expect(start).to_be_enabled()
    expect(page.get_by_label("Impedance gain model")).to_have_value(re.compile(r"\d+"))
    shoot("scan-new")


def _wait_robots_idle(server: Server, timeout_s: float = 60.0) -> None:
    """Until no robot is scanning (a stopped scan's worker has exited): the next test's form lists it as free."""
    deadline = time.monotonic() + timeout_s
    with server.api() as api:
        headers = {"Authorization": f"Bearer {server.admin_token()}"}
        while True:
            robots = api.get("/robots", headers=headers).json()["items"]
            if all(r["activity"] != "scanning" for r in robots):
                return
            assert time.monotonic() < deadline, f"robots still busy after {timeout_s:g} s: {robots}"
            time.sleep(0.2)


def test_the_scan_region_is_clicked_on_a_depth_image_and_goes_with_the_scan(
    page: Page, server: Server, shoot: Shoot
) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/scans/new?patient={patient_id}")
    state = page.locator("#region-state")
    expect(state).to_have_text("Not marked: the simulated technician marks L5–T1.")
    page.get_by_role("button", name="Take depth image").click()
    canvas = page.locator("#region-canvas")
    expect(canvas).to_be_visible(timeout=60_000)  # rendered by the server (about a second, more on a busy machine)
    box = canvas.bounding_box()
    assert box is not None
    scale = box["width"] / 640  # the canvas may be drawn smaller than the image
    canvas.click(position={"x": 330 * scale, "y": 175 * scale})  # the lumbar back (far from the camera: top)
    expect(state).to_contain_text("now click the end (T1)")
    _fill_checklist(page)
    start = page.get_by_role("button", name="Start scan")
    expect(start).to_be_disabled()  # half a region is not a region
    canvas.click(position={"x": 330 * scale, "y": 360 * scale})  # the upper back, near the head end's camera
    expect(state).to_contain_text("Marked: L5 at")
    expect(start).to_be_enabled()
    shoot("scan-region")
    start.click()
    page.wait_for_url(re.compile(r"/scans/\d+/live$"))
    scan_id = int(re.search(r"/scans/(\d+)/live", page.url).group(1))  # type: ignore[union-attr]
    with server.api() as api:
        headers = {"Authorization": f"Bearer {server.admin_token()}"}
        api.post(f"/scans/{scan_id}/stop", headers=headers).raise_for_status()  # the region is what is checked
        scan = api.get(f"/scans/{scan_id}", headers=headers).json()
    marked = [e for e in scan["events"] if "region" in e["data"]]
    assert marked and marked[0]["message"].startswith("scan region L5–T1 ("), scan["events"]
    assert marked[0]["data"]["region"]["marked_by"].startswith(f"{ADMIN[0]} (console, depth image ")
    # done, not aborted: the board job took the region parameter (and the table's phantom_dir) without complaint
    expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=60_000)
    # The next test starts a scan on the same robot: it must be free again (its worker gone), not still stopping.
    _wait_robots_idle(server)


def test_live_view_shows_the_force_moving_and_stop_ends_the_scan(page: Page, server: Server) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    scan_id = _start_scan(page, server, patient_id)
    stop = page.locator("#stop-scan")
    expect(stop).to_have_text("Stop scan")
    expect(page.get_by_text("This is not the hardware emergency stop")).to_be_visible()
    _wait_live(page, "window.sonospineLive.received > 30")
    first = _live(page)
    _wait_live(page, f"window.sonospineLive.lastTime > {first['lastTime']} + 0.5")
    later = _live(page)
    assert later["rendered"] > first["rendered"], "the force plot did not redraw"
    assert 5.0 < later["lastForce"] < 15.0  # pressing at about the 10 N target of the board run
    assert page.evaluate("() => document.querySelector('#force-chart .uplot canvas').width > 0")
    expect(page.locator("#progress-text")).to_have_text("not reported by this job")  # the board run has no spine
    expect(page.locator("#us-caption")).to_contain_text("sends no ultrasound frames")

    # Stop stays on screen wherever the page is scrolled.
    page.mouse.wheel(0, 4000)
    page.wait_for_timeout(200)
    box = stop.bounding_box()
    viewport_height = page.viewport_size["height"] if page.viewport_size else 0
    assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= viewport_height

    # Stopped within seconds of the first samples: the board run lasts BOARD_DURATION_S, and the 3D scene (which
    # can take tens of seconds to load in software WebGL on a busy machine) is checked after the stop.
    stop.focus()
    page.keyboard.press("Enter")  # the keyboard reaches it as well as the mouse
    expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=30_000)
    expect(stop).to_be_disabled()
    with server.api() as api:
        scan = api.get(f"/scans/{scan_id}", headers={"Authorization": f"Bearer {server.admin_token()}"}).json()
    assert scan["state"] == "done"
    messages = [e["message"] for e in scan["events"]]
    assert "stop: stopped from the live view by admin" in messages, messages
    assert scan["report"]["completed"] is False  # stopped before the board run's end
    # The 3D scene (viser, its own process behind the same-origin relay) still shows this scan.
    page.locator("#scene").scroll_into_view_if_needed()
    scene = _scene_of(page, scan_id)
    expect(scene.get_by_text("board", exact=True)).to_be_visible()


def test_live_updates_keep_up_at_20_hz_or_more(page: Page, server: Server, shoot: Shoot) -> None:
    """Telemetry arrives at the worker's 100 Hz; the page draws every animation frame that has new samples
    (drop-oldest queue, so it never falls behind). Measured with the 3D scene hidden: in this headless browser
    WebGL runs in software on a shared 2-core machine, and the scene would measure that, not the page."""
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    page.evaluate("() => localStorage.setItem('sonospine.scene', 'hidden')")
    scan_id = _start_scan(page, server, patient_id)
    expect(page.locator("#scene")).to_be_hidden()
    _wait_live(page, "window.sonospineLive.received > 30")
    start = _live(page)
    t0 = time.monotonic()
    page.wait_for_timeout(2000)
    end = _live(page)
    elapsed = time.monotonic() - t0
    received_hz = (end["received"] - start["received"]) / elapsed
    drawn_hz = (end["rendered"] - start["rendered"]) / elapsed
    assert received_hz >= LIVE_RATE_MIN_HZ, f"telemetry reached the page at {received_hz:.0f} Hz"
    assert drawn_hz >= LIVE_RATE_MIN_HZ, f"the plots redrew at {drawn_hz:.0f} Hz"
    assert end["lag"] < 0.25, f"the newest drawn sample is {end['lag']:.2f} s behind the newest received"
    page.get_by_role("button", name="Show 3D scene").click()
    expect(page.locator("#scene")).to_be_visible()
    page.evaluate("() => localStorage.removeItem('sonospine.scene')")
    _scene_of(page, scan_id)
    page.set_viewport_size({"width": 1280, "height": 1300})
    page.evaluate("() => window.scrollTo(0, 0)")
    page.wait_for_timeout(500)
    shoot("scan-live", full_page=False)  # for the docs: the run may have ended by now on a busy machine
    page.set_viewport_size({"width": 1280, "height": 900})
    page.get_by_role("button", name="Stop scan").click()
    expect(page.locator("#scan-ended")).to_be_visible(timeout=30_000)


def test_a_short_scan_runs_to_its_end_and_shows_its_result(page: Page, server: Server, shoot: Shoot) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    scan_id = _start_scan(page, server, patient_id)
    expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=90_000)
    page.get_by_role("link", name="View the result").click()
    page.wait_for_url(f"**/scans/{scan_id}")
    expect(page.locator("#result-state")).to_contain_text("done")
    # The board job measures no curvature; the page says so rather than showing empty angles.
    expect(page.locator("#no-curvature")).to_contain_text("measures no curvature")
    expect(page.locator("#summary")).to_contain_text("qp failures")
    # Ran to its end with the live view and the 3D scene open: no stop, no safety event (such as a backend
    # that went silent for the worker while it served the page).
    expect(page.locator("#safety-list")).to_have_text("None.")
    expect(page.locator("#summary")).to_contain_text(re.compile(r"completed\s*true"))
    expect(page.get_by_role("button", name="DICOM image")).to_be_disabled()
    expect(page.get_by_role("button", name="FHIR DiagnosticReport")).to_be_disabled()
    with page.expect_download() as info:
        page.get_by_role("button", name="PDF report").click()
    download = info.value
    assert download.suggested_filename == f"scan-{scan_id}.pdf"
    assert Path(download.path()).read_bytes().startswith(b"%PDF-")
    expect(page.get_by_role("button", name="telemetry.csv")).to_be_visible()
    shoot("scan-result")

    page.goto(f"{server.url}/patients/{patient_id}")
    expect(page.get_by_role("link", name=f"#{scan_id}")).to_be_visible()
    expect(page.locator("#angle-trend")).to_contain_text("No measured scans yet")
    shoot("patient")


@pytest.fixture(scope="module")
def scan_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A second server whose scans run the full scan job on a phantom made for it (``tests/e2e/phantom.json``).

    Its job parameters are ``SONOSPINE_E2E_SCAN_PARAMS`` (JSON) if set, else the phantom folder and the speed
    6 mm/s (below the 10 mm/s cap: a T1–L5 sweep in about 75 s), as the scan plan names them."""
    from controller.worker.jobs import JOB_NAMES

    if "scan" not in JOB_NAMES:
        pytest.skip("the full scan job is not registered in controller.worker.jobs yet (only the board job runs)")
    root = tmp_path_factory.mktemp("e2e-scan-server")
    phantom_dir = root / "phantom"
    subprocess.run(
        [sonospine_command(), "phantom", "make", str(PHANTOM_SPEC), "--out", str(phantom_dir)],
        check=True,
        capture_output=True,
    )
    params = os.environ.get("SONOSPINE_E2E_SCAN_PARAMS") or json.dumps(
        {"phantom_dir": str(phantom_dir), "speed_mm_s": 6.0}
    )
    # Paced to real time: the detector runs beside the loop at the frame rate, and the job checks it keeps up.
    worker_env = {"SONOSPINE_WORKER__SCAN_JOB": "scan", "SONOSPINE_WORKER__JOB_PARAMS": params}
    running = start_server(root, worker_env)
    running.ensure_admin()
    yield running
    stop_server(running)


def test_coronal_image_and_angles_of_a_full_scan(page: Page, scan_server: Server, shoot: Shoot) -> None:
    """Runs once the worker offers the full scan job ('scan'): a scan of the phantom to its end, then the result
    page shows the coronal image with the curves drawn on it and the measured angles, the DICOM and FHIR
    downloads are enabled, and the patient's angle trend has its first point. Nothing here is faked."""
    server = scan_server
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    scan_id = _start_scan(page, server, patient_id)
    _wait_live(page, "window.sonospineLive.frames > 2", timeout_s=120)
    expect(page.locator("#us-caption")).to_contain_text("confidence")
    expect(page.locator("#progress-text")).to_contain_text("%")
    expect(page.locator("#scan-ended")).to_contain_text("The scan ended: done", timeout=900_000)
    page.get_by_role("link", name="View the result").click()
    page.wait_for_url(f"**/scans/{scan_id}")
    expect(page.locator("#coronal-image")).to_be_visible()
    assert page.evaluate("() => document.querySelector('#coronal-image').naturalWidth") > 0
    expect(page.locator("#max-cobb")).to_contain_text(re.compile(r"\d+\.\d °"))
    # The curves are drawn on the image: by the measurement itself (coronal_annotated.png), or by the page.
    drawn = page.locator("#coronal-image[data-annotated=true], #coronal .overlay line")
    expect(drawn.first).to_be_attached()
    expect(page.locator("table").filter(has_text="Cobb estimate").locator("tbody tr").first).to_be_visible()
    expect(page.get_by_role("button", name="DICOM image")).to_be_enabled()
    expect(page.get_by_role("button", name="FHIR DiagnosticReport")).to_be_enabled()
    shoot("scan-result-measured")
    page.goto(f"{server.url}/patients/{patient_id}")
    expect(page.locator("#angle-trend .uplot")).to_be_visible()  # the trend of the angles now has a point
    shoot("patient-trend")


# -- technician ------------------------------------------------------------------------------------------------------


def test_record_two_demonstrations_fit_a_model_and_approve_it(
    page: Page, server: Server, console_log: ConsoleLog, shoot: Shoot
) -> None:
    sign_in(page, server, path="/demonstrations")
    page.get_by_label("Phantom").fill("parametric-back")
    page.get_by_role("button", name="Start teach session").click()
    page.wait_for_url(re.compile(r"/demonstrations/\d+$"))
    # Two demonstrations, then two more from another seed: the fit needs at least four (their spread must span
    # every axis of each quantity), and says so if given fewer.
    for seed, total in (("0", 2), ("1", 4)):
        page.get_by_label("How many").fill("2")
        page.get_by_label("Seed").fill(seed)
        page.get_by_role("button", name="Record in simulation").click()
        expect(page.locator("#demo-list input[type=checkbox]")).to_have_count(total, timeout=60_000)
    expect(page.locator("#fit-selection")).to_have_text("4 demonstration(s) selected.")
    shoot("session")
    page.get_by_label("Model name").fill("e2e model")
    page.get_by_role("button", name="Fit gain model").click()
    expect(page.locator("#fit-status")).to_contain_text("Fitted", timeout=120_000)
    expect(page.locator("#fit-progress")).to_have_attribute("value", "1")
    page.get_by_role("link", name="Open e2e model").click()
    page.wait_for_url(re.compile(r"/gain-models/\d+$"))
    expect(page.locator("#fit-chart .uplot")).to_be_visible()
    expect(page.locator("#stiffness-chart .uplot")).to_be_visible()
    assert page.locator("#fit-chart .u-legend .u-series").count() == 4 + 3  # 4 demonstrations, GMR mean, ±2σ
    page.get_by_label("Position axis").select_option("1")
    expect(page.locator("#fit-chart")).to_contain_text("Position y")
    expect(page.locator("#approval")).to_have_text("not approved")
    # Approval needs a confirmation and a second person: the one who fitted the model is told so, nothing changes.
    expect(page.get_by_role("button", name="Approve for scans")).to_be_disabled()
    page.get_by_label("I have reviewed this fit").check()
    console_log.allow("status of 409")  # the fitter's own approval is refused; the page says why, in the form
    page.get_by_role("button", name="Approve for scans").click()
    expect(page.locator("#approve-form .form-error")).to_contain_text("a second person must approve it")
    expect(page.locator("#approval")).to_have_text("not approved")
    shoot("gain-model")

    page.get_by_role("link", name="Demonstrations").first.click()
    expect(page.get_by_role("link", name="e2e model")).to_be_visible()
    session_link = page.locator("table").first.get_by_role("link").first
    session_link.click()
    page.get_by_role("button", name="Stop session").click()
    expect(page.locator("#session-state")).to_have_text("stopped")
    page.get_by_role("link", name="Demonstrations").first.click()
    shoot("demonstrations")


def test_a_demonstration_guided_in_the_3d_view_lands_in_its_session(page: Page, server: Server, shoot: Shoot) -> None:
    """The teach handle appears in the scene while a session records on the simulated arm; recording with the
    scene's own buttons stores a demonstration in the session. (Dragging the handle is covered in
    tests/frontend: a pointer drag on a WebGL gizmo is not something this test can aim reliably.)"""
    sign_in(page, server, path="/demonstrations")
    page.get_by_label("Notes").fill("guided in the 3D view")
    page.get_by_role("button", name="Start teach session").click()
    page.wait_for_url(re.compile(r"/demonstrations/\d+$"))
    scene = page.frame_locator("#teach-scene")
    expect(scene.get_by_text(re.compile(r"Teach session \d+ · drag the handle"))).to_be_visible(timeout=60_000)
    # The scene draws WebGL in software here, and on a busy machine its frame answers slowly: each action in it
    # waits for the state the one before caused.
    save = scene.get_by_role("button", name="Stop and save")
    _click_in_scene(scene.get_by_role("button", name="Start recording"))
    expect(save).to_be_enabled(timeout=SCENE_ACTION_MS)
    page.wait_for_timeout(2500)  # what is recorded: 2.5 s of the arm held in teach mode
    _click_in_scene(save)
    expect(scene.get_by_text(re.compile(r"Saved demonstration 1 \("))).to_be_visible(timeout=30_000)
    expect(page.locator("#demo-list input[type=checkbox]")).to_have_count(1, timeout=15_000)
    _close_webgl_notice(scene)
    page.locator("#teach-scene").scroll_into_view_if_needed()
    shoot("session-teach", full_page=False)
    page.get_by_role("button", name="Stop session").click()
    expect(page.locator("#session-state")).to_have_text("stopped")


def test_presets_show_problems_inline(page: Page, server: Server, console_log: ConsoleLog, shoot: Shoot) -> None:
    sign_in(page, server, path="/presets")
    row = page.get_by_role("form", name="preset normal")
    upper = row.get_by_label("Highest BMI of preset normal (kg/m², exclusive)")
    upper.fill("17")
    expect(row.get_by_text("Must be above the lower bound (18.5)")).to_be_visible()
    upper.fill("25")
    expect(row.get_by_text("Must be above the lower bound")).to_be_hidden()
    new = page.get_by_role("form", name="new preset")
    new.get_by_label("Name of new preset").fill("overlapping")
    new.get_by_label("Lowest BMI of new preset (kg/m², inclusive)").fill("20")
    new.get_by_label("Highest BMI of new preset (kg/m², exclusive)").fill("22")
    new.get_by_label("Target force of new preset (N)").fill("11")
    console_log.allow("status of 409")  # the server refuses the overlap; the page shows why, next to the form
    new.get_by_role("button", name="Add preset").click()
    expect(new.locator(".form-error")).to_contain_text("overlaps")
    shoot("presets")


def test_robots_page_lists_the_simulated_arm(page: Page, server: Server, shoot: Shoot) -> None:
    sign_in(page, server, path="/robots")
    expect(page.get_by_role("cell", name="sim-1", exact=True)).to_be_visible()
    expect(page.get_by_role("button", name="Stop robot sim-1")).to_be_visible()
    expect(page.get_by_label("Address (xArm only)")).to_be_disabled()
    page.get_by_label("Kind").select_option("xarm")
    expect(page.get_by_label("Address (xArm only)")).to_be_enabled()
    shoot("robots")
    page.goto(server.url + "/users")
    expect(page.get_by_role("cell", name=ADMIN[0], exact=True).first).to_be_visible()
    shoot("users")


def test_an_aborted_scan_keeps_the_robot_stopped_until_a_person_acknowledges(
    page: Page, server: Server, shoot: Shoot
) -> None:
    """Robot stop during a scan → the scan ends aborted and the robot's stop is latched: the result page and the
    new-scan form say so, Start stays disabled, and only "Acknowledge stop" (confirmed) makes the robot ready."""
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path=f"/patients/{patient_id}")
    scan_id = _start_scan(page, server, patient_id)
    _wait_live(page, "window.sonospineLive.received > 10")
    page.goto(server.url + "/robots")
    page.get_by_role("button", name="Stop robot sim-1").click()
    notice = page.get_by_role("region", name="Robot sim-1 is stopped")
    expect(notice).to_be_visible(timeout=60_000)  # the page follows the scan until it has retracted and ended
    expect(notice.locator(".stop-reason")).to_contain_text("robot stop by")
    expect(notice.get_by_role("link", name=f"scan #{scan_id}")).to_be_visible()
    sim_1 = page.get_by_role("row").filter(has=page.get_by_role("cell", name="sim-1", exact=True))
    expect(sim_1.get_by_role("cell", name="stopped", exact=True)).to_be_visible()
    assert page.evaluate(A11Y_AUDIT) == []
    shoot("robots-stopped")

    notice.get_by_role("link", name=f"scan #{scan_id}").click()
    page.wait_for_url(f"**/scans/{scan_id}")
    expect(page.locator("#result-state")).to_contain_text("aborted")
    expect(page.locator("#robot-stop")).to_contain_text("stays stopped until a person acknowledges the stop")

    page.goto(f"{server.url}/scans/new?patient={patient_id}")
    _choose_robot(page, "sim-1")
    _fill_checklist(page)
    expect(page.locator("#robot-stopped")).to_contain_text("Robot sim-1 is stopped")
    expect(page.get_by_role("button", name="Start scan")).to_be_disabled()
    expect(page.locator("#start-why")).to_contain_text("robot sim-1 is stopped (robot stop by")

    page.locator("#robot-stopped").get_by_role("link", name="Robots page").click()
    page.wait_for_url("**/robots")
    acknowledge = page.get_by_role("button", name="Acknowledge stop of robot sim-1")
    acknowledge.click()
    dialog = page.get_by_role("dialog", name="Acknowledge the stop of sim-1?")
    expect(dialog).to_be_visible()
    page.keyboard.press("Escape")  # cancelled: still stopped
    expect(dialog).to_be_hidden()
    expect(notice).to_be_visible()
    acknowledge.focus()
    page.keyboard.press("Enter")
    dialog.get_by_label("Note (optional)").fill("probe retracted, phantom checked")
    dialog.get_by_role("button", name="Acknowledge stop").click()
    expect(notice).to_be_hidden()
    expect(sim_1.get_by_role("cell", name="idle", exact=True)).to_be_visible()
    with server.api() as api:
        robot = api.get("/robots/1", headers={"Authorization": f"Bearer {server.admin_token()}"}).json()
    assert robot["stop_latched"] is None and robot["activity"] == "idle"

    page.goto(f"{server.url}/scans/new?patient={patient_id}")
    _choose_robot(page, "sim-1")
    _fill_checklist(page)
    expect(page.locator("#robot-stopped")).to_be_hidden()
    expect(page.get_by_role("button", name="Start scan")).to_be_enabled()


# -- accessibility ---------------------------------------------------------------------------------------------------

A11Y_AUDIT = """() => {
  const problems = [];
  const text = (id) => document.getElementById(id)?.textContent || '';
  const name = (el) => (el.getAttribute('aria-label') || '').trim()
    || (el.getAttribute('aria-labelledby') || '').split(' ').map(text).join(' ').trim()
    || (el.id && document.querySelector(`label[for="${el.id}"]`)?.textContent.trim())
    || el.closest('label')?.textContent.trim() || '';
  for (const el of document.querySelectorAll('main input, main select, main textarea')) {
    if (el.type !== 'hidden' && !name(el)) problems.push(`unlabelled ${el.tagName.toLowerCase()} ${el.name || el.id}`);
  }
  for (const el of document.querySelectorAll('button, a[href]')) {
    const nameless = !(el.textContent.trim() || el.getAttribute('aria-label'));
    if (nameless) problems.push(`nameless ${el.tagName.toLowerCase()}`);
  }
  for (const el of document.querySelectorAll('img')) if (!el.hasAttribute('alt')) problems.push('img without alt');
  for (const el of document.querySelectorAll('iframe')) if (!el.title) problems.push('iframe without title');
  const h1 = document.querySelectorAll('h1').length;
  if (h1 !== 1) problems.push(`${h1} h1 headings`);
  // Contrast (WCAG 2.1 AA, 4.5:1 for text) of every visible text-bearing control and paragraph.
  const rgb = (c) => c.match(/[\\d.]+/g).map(Number);
  const channel = (v) => { v /= 255; return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; };
  const lum = ([r, g, b]) => 0.2126 * channel(r) + 0.7152 * channel(g) + 0.0722 * channel(b);
  const background = (el) => { for (let e = el; e; e = e.parentElement) { const c = getComputedStyle(e).backgroundColor;
    const v = rgb(c); if (v.length < 4 || v[3] > 0.5) return v.slice(0, 3); } return [255, 255, 255]; };
  for (const el of document.querySelectorAll('button, a, label, p, td, th, dt, dd, h1, h2, legend, .help, .error')) {
    if (!el.offsetParent || !el.textContent.trim() || el.closest('.uplot')) continue;
    const fg = rgb(getComputedStyle(el).color).slice(0, 3), bg = background(el);
    const [a, b] = [lum(fg), lum(bg)].sort((x, y) => y - x);
    const ratio = (a + 0.05) / (b + 0.05);
    if (ratio < 4.5) problems.push(`contrast ${ratio.toFixed(2)} for "${el.textContent.trim().slice(0, 30)}"`);
  }
  return problems;
}"""


def test_every_page_is_labelled_keyboard_reachable_and_in_contrast(page: Page, server: Server) -> None:
    patient_id = _ensure_patient(page, server)
    sign_in(page, server, path="/patients")
    with server.api() as api:
        headers = {"Authorization": f"Bearer {server.admin_token()}"}
        scans = api.get("/scans", params={"limit": 1}, headers=headers).json()["items"]
        if scans:
            scan_id = scans[0]["id"]
        else:  # run on its own: a scan record that ended before it started is enough for the pages
            body = {"patient_id": patient_id, "robot_id": 1, "target_force_n": 10.0}
            scan_id = api.post("/scans", json=body, headers=headers).json()["id"]
            api.post(f"/scans/{scan_id}/abort", headers=headers).raise_for_status()
        model_id = api.get("/gain-models", headers=headers).json()["items"][0]["id"]
        session_id = api.get("/demonstrations/sessions", headers=headers).json()["items"][0]["id"]
    pages = [
        "/patients",
        "/patients/new",
        f"/patients/{patient_id}",
        f"/scans/new?patient={patient_id}",
        f"/scans/{scan_id}",
        f"/scans/{scan_id}/live",
        "/robots",
        "/presets",
        "/demonstrations",
        f"/demonstrations/{session_id}",
        f"/gain-models/{model_id}",
        "/users",
    ]
    failures = {}
    for path in pages:
        page.goto(server.url + path)
        page.locator("main h1").wait_for()
        page.wait_for_load_state("networkidle")
        problems = page.evaluate(A11Y_AUDIT)
        if problems:
            failures[path] = problems
    assert not failures, failures

    # Keyboard: the skip link is the first stop and lands in the content; every control is reachable by Tab.
    page.goto(f"{server.url}/scans/new?patient={patient_id}")
    page.locator("#start-scan").wait_for()
    page.keyboard.press("Tab")
    assert page.evaluate("() => document.activeElement.textContent") == "Skip to content"
    page.keyboard.press("Enter")
    reached = set()
    for _ in range(40):
        page.keyboard.press("Tab")
        reached.add(page.evaluate("() => document.activeElement.id || document.activeElement.name || ''"))
    assert {"check-gel", "check-positioned", "check-estop"} <= reached
    page.focus("#check-gel")  # and the checklist ticks with the space bar
    page.keyboard.press("Space")
    assert page.is_checked("#check-gel")


def test_login_page_is_accessible_signed_out(page: Page, server: Server) -> None:
    server.ensure_admin()
    page.goto(server.url + "/login")
    page.locator("main h1").wait_for()
    assert page.evaluate(A11Y_AUDIT) == []
    assert page.evaluate("() => document.activeElement.name") == "username"  # focus starts in the form
    page.keyboard.press("Tab")
    assert page.evaluate("() => document.activeElement.name") == "password"
