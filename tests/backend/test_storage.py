"""The data folder's health: a read-only folder is said in one sentence at start-up, and a disk below the reserve
refuses a scan before anything is written or moves."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, scan_state


@pytest.fixture
def read_only_folder(tmp_path: Path) -> Iterator[Path]:
    """A read-only file system (root ignores file permissions, so a mount it is)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a read-only file system here: {mounted.stderr.decode().strip()}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def test_serve_on_a_read_only_data_folder_says_so_in_one_sentence(read_only_folder: Path) -> None:
    env = {**os.environ, "SONOSPINE_DATA_DIR": str(read_only_folder / "data")}
    env.pop("SONOSPINE_DATABASE_URL", None)
    done = subprocess.run(
        [str(Path(sys.executable).with_name("sonospine")), "serve", "--port", "1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "cannot be written (Read-only file system)" in lines[0] and "SONOSPINE_DATA_DIR" in lines[0]


@pytest.fixture
def state(state: AppState) -> AppState:
    state.settings.storage_reserve_mb = 1_000_000_000  # a petabyte: more than any disk here has free
    return state


def test_a_scan_is_refused_before_it_starts_when_the_disk_is_below_the_reserve(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers)
    response = client.post(f"/api/v1/scans/{scan_id}/start", headers=headers)
    assert response.status_code == 507 and response.json()["code"] == "insufficient_storage"
    assert (
        "MB free for the artifact folder" in response.json()["detail"]
        and "storage_reserve_mb" in response.json()["detail"]
    )
    scan = scan_state(client, scan_id, headers)
    assert scan["state"] == "queued" and state.supervisor.worker(scan_id) is None  # nothing written, nothing moved
