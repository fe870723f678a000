"""A real Orthanc per test (DICOMweb and worklist plugins), and an app configured to use it as its archive."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.api.app import build_state
from backend.api.state import AppState
from backend.db.tables import Role
from backend.settings import ArchiveSettings, DicomSettings
from models.reconstruction.frames import FrameBatch
from models.reconstruction.store import write_frames
from tests import orthanc
from tests.backend.conftest import Actor, make_settings
from tests.backend.exports_fixtures import finish_scan
from tests.backend.helpers import create_scan

INSTITUTION = "St. Example General Hospital"


@pytest.fixture
def archive(tmp_path: Path) -> Iterator[orthanc.OrthancServer]:
    if not orthanc.available():
        pytest.fail("Orthanc with its DICOMweb and worklist plugins is not installed; run `make orthanc`")
    with orthanc.running(tmp_path / "orthanc") as server:
        yield server


@pytest.fixture
def archive_settings(archive: orthanc.OrthancServer) -> ArchiveSettings:
    return ArchiveSettings(
        dicomweb_url=archive.dicomweb_url,
        worklist_host="127.0.0.1",
        worklist_port=archive.dicom_port,
        worklist_aet=orthanc.AET,
        poll_s=0.1,
        retry_base_s=0.2,
        retry_max_s=1.0,
        max_attempts=50,
    )


@pytest.fixture
def state(database_url: str, tmp_path: Path, archive_settings: ArchiveSettings) -> Iterator[AppState]:
    settings = make_settings(database_url, tmp_path).model_copy(
        update={"archive": archive_settings, "dicom": DicomSettings(institution_name=INSTITUTION)}
    )
    app_state = build_state(settings)
    yield app_state
    app_state.engine.dispose()


def sweep_frames(n: int = 12) -> FrameBatch:
    """``n`` frames 480 × 640 along a sweep that climbs 3 mm a frame and tilts the probe (a curved back)."""
    rng = np.random.default_rng(5)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        tilt = np.radians(-15.0 + 30.0 * k / max(n - 1, 1))  # about the patient's x axis
        c, s = np.cos(tilt), np.sin(tilt)
        poses[k, :3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.diag([1.0, -1.0, -1.0])
        poses[k, :3, 3] = [0.001 * k, 0.003 * k, 0.04]
    f32 = np.zeros(n, np.float32)
    return FrameBatch(
        images=rng.integers(0, 255, (n, 480, 640), dtype=np.uint8),
        T_patient_probe=poses,
        time_s=np.arange(n) * 0.1,
        force_n=np.full(n, 9.0),
        det_ran=np.ones(n, bool),
        det_present=np.ones(n, bool),
        det_confidence=f32 + 0.9,
        det_x_px=f32 + 320,
        det_y_px=f32 + 100,
        det_lateral_mm=f32,
    )


@pytest.fixture
def done_scan(client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]) -> int:
    scan_id = create_scan(
        client,
        seeded,
        actors[Role.clinician].headers,
        accession_number="ACC-7781",
        requested_procedure_id="RP-12",
        study_instance_uid="2.25.313374591024818327451270137265601238",
    )
    write_frames(state.store.scan_dir(scan_id) / "frames", sweep_frames())
    finish_scan(state, scan_id)
    return scan_id


def export_json(client: TestClient, scan_id: int, headers: dict[str, str]) -> list[dict[str, Any]]:
    response = client.get(f"/api/v1/scans/{scan_id}/exports", headers=headers)
    assert response.status_code == 200, response.text
    return response.json()  # type: ignore[no-any-return]
