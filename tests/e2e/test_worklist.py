"""The worklist flow in the browser: the new-scan page pulls today's exams from a real Orthanc worklist, a chosen
entry creates the patient and starts the scan with the order's accession number; a bad entry is refused on the
page with its reason."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from tests import orthanc
from tests.backend.archive.worklist_files import write_entry
from tests.e2e.conftest import (
    BOARD_DURATION_S,
    BOARD_SPEED_M_S,
    ConsoleLog,
    Server,
    sign_in,
    start_server,
    stop_server,
)

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Iterator[orthanc.OrthancServer]:
    if not orthanc.available():
        pytest.fail("Orthanc with its DICOMweb and worklist plugins is not installed; run `make orthanc`")
    with orthanc.running(tmp_path_factory.mktemp("e2e-orthanc")) as server:
        yield server


@pytest.fixture(scope="module")
def archive_server(tmp_path_factory: pytest.TempPathFactory, archive: orthanc.OrthancServer) -> Iterator[Server]:
    """A console whose archive is the Orthanc above (its worklist by C-FIND, its DICOMweb for exports)."""
    env = {
        "SONOSPINE_WORKER__SCAN_JOB": "board",
        "SONOSPINE_WORKER__JOB_PARAMS": json.dumps({"duration_s": BOARD_DURATION_S, "speed_m_s": BOARD_SPEED_M_S}),
        "SONOSPINE_ARCHIVE__DICOMWEB_URL": archive.dicomweb_url,
        "SONOSPINE_ARCHIVE__WORKLIST_HOST": "127.0.0.1",
        "SONOSPINE_ARCHIVE__WORKLIST_PORT": str(archive.dicom_port),
        "SONOSPINE_ARCHIVE__WORKLIST_AET": orthanc.AET,
    }
    running = start_server(tmp_path_factory.mktemp("e2e-archive-server"), env)
    yield running
    stop_server(running)


def test_a_worklist_entry_becomes_a_patient_and_a_scan_with_its_order(
    page: Page, archive_server: Server, archive: orthanc.OrthancServer, screenshot_dir: Path, console_log: ConsoleLog
) -> None:
    console_log.allow("status of 422")  # the entry without a patient ID is refused on purpose
    study = write_entry(
        archive.worklists, "today", patient_id="MRN-WL-01", patient_name="Roe^Ann", accession="ACC-9001"
    )
    write_entry(archive.worklists, "anonymous", patient_id=None, patient_name="Nobody^Known", accession="ACC-9002")
    sign_in(page, archive_server, path="/scans/new")
    page.get_by_role("button", name="Load today's worklist").click()
    rows = page.locator("#worklist tbody tr")
    expect(rows).to_have_count(2)
    expect(page.locator("#worklist")).to_contain_text("Roe, Ann (MRN-WL-01)")
    page.screenshot(path=str(screenshot_dir / "scan-new-worklist.png"), full_page=True)

    page.locator("button.worklist-use[data-accession='ACC-9002']").click()
    expect(page.locator("#worklist-error")).to_contain_text("no patient ID")

    page.locator("button.worklist-use[data-accession='ACC-9001']").click()
    page.wait_for_url(re.compile(r"/scans/new\?patient=\d+&accession=ACC-9001"))
    expect(page.locator("#scan-order")).to_contain_text("ACC-9001")
    for name in ("gel", "positioned", "emergency stop"):
        page.get_by_role("checkbox", name=re.compile(name, re.I)).check()
    page.get_by_role("button", name="Start scan").click()
    page.wait_for_url(re.compile(r"/scans/\d+/live$"))
    scan_id = int(re.search(r"/scans/(\d+)/live", page.url).group(1))  # type: ignore[union-attr]
    with archive_server.api() as api:
        headers = {"Authorization": f"Bearer {archive_server.admin_token()}"}
        scan = api.get(f"/scans/{scan_id}", headers=headers).json()
        patient = api.get(f"/patients/{scan['patient_id']}", headers=headers).json()
    assert (scan["accession_number"], scan["study_instance_uid"]) == ("ACC-9001", study)
    assert (patient["mrn"], patient["family_name"]) == ("MRN-WL-01", "Roe")
    page.get_by_role("button", name="Stop scan").click()
