"""The scan region clicked in the console: a depth snapshot of the robot's table, marks on it → the worker's region.

The sim robot's table holds the default phantom (``job_params.phantom_dir``, as a deployment sets it); the worker
runs ``HoldJob``, which reports back the region it was handed. The world's truth is read here only to know where
to click.
"""

from __future__ import annotations

import io
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from backend.services.depth_snapshots import KEEP_S
from controller.sensing.marks import DepthSnapshot
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, wait_for_state

SNAPSHOT_ID = "0123456789abcdef0123456789abcdef"


@pytest.fixture(scope="module")
def phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from controller.world.config import DEFAULT_PHANTOM_SPEC
    from models.phantom import build_phantom, load_spec

    folder = tmp_path_factory.mktemp("phantom") / "right-thoracic-30"
    build_phantom(load_spec(DEFAULT_PHANTOM_SPEC)).save(folder)
    return folder


@pytest.fixture
def worker_options(phantom_dir: Path) -> dict[str, Any]:
    return {"job_params": {"ticks": 40, "phantom_dir": str(phantom_dir)}}


@pytest.fixture(scope="module")
def rendered(phantom_dir: Path) -> tuple[DepthSnapshot, dict[str, list[float]]]:
    """One snapshot of the table (rendered once for the module) and the pixels over L5, L3 and T1."""
    from controller.worker.rig import RobotRecord, depth_snapshot
    from controller.world import WorldConfig
    from controller.world.sim_world import SimWorld

    snapshot = depth_snapshot(RobotRecord("sim", "sim-1"), phantom_dir=phantom_dir)
    world = SimWorld(WorldConfig(phantom_dir=phantom_dir))
    T_camera_world = np.linalg.inv(snapshot.T_robot_camera)
    k = snapshot.intrinsics
    pixels = {}
    for level in ("L5", "L3", "T1"):
        tip = world.truth.level(level).sp_tip_mm
        p = world.patient_point_world_m(float(tip[0]), float(tip[1]))
        x, y, z = T_camera_world[:3, :3] @ p + T_camera_world[:3, 3]
        pixels[level] = [float(k.fx_px * x / z + k.cx_px), float(k.fy_px * y / z + k.cy_px)]
    return snapshot, pixels


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


@pytest.fixture
def stored(state: AppState, seeded: dict[str, int], rendered: tuple[DepthSnapshot, Any]) -> dict[str, list[float]]:
    """The module's snapshot kept as robot ``seeded['robot']``'s snapshot ``SNAPSHOT_ID``; the pixels to click."""
    state.store.put(f"depth-snapshots/{seeded['robot']}/{SNAPSHOT_ID}.npz", rendered[0].to_npz())
    return rendered[1]


def test_a_depth_snapshot_is_rendered_kept_and_shown(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str], actors: dict[Role, Actor]
) -> None:
    from PIL import Image

    url = f"/api/v1/robots/{seeded['robot']}/depth-snapshots"
    response = client.post(url, headers=clinician)
    assert response.status_code == 201, response.text
    snap = response.json()
    assert (snap["width"], snap["height"], snap["robot_id"]) == (640, 480, seeded["robot"])
    assert (state.store.root / "depth-snapshots" / str(seeded["robot"]) / f"{snap['id']}.npz").is_file()
    image = client.get(f"{url}/{snap['id']}.png", headers=clinician)
    assert image.status_code == 200 and image.headers["content-type"] == "image/png"
    png = Image.open(io.BytesIO(image.content))
    assert png.size == (640, 480)
    assert np.asarray(png).max() > 200  # the back, bright (near) on black
    assert client.get(f"{url}/{'f' * 32}.png", headers=clinician).status_code == 404
    assert client.post(url, headers=actors[Role.technician].headers).status_code == 403  # may not start scans

    # A day later the next snapshot removes the old one (a scan keeps its region, not the image).
    folder = state.store.root / "depth-snapshots" / str(seeded["robot"])
    day_ago = time.time() - KEEP_S - 60
    for path in folder.iterdir():
        os.utime(path, (day_ago, day_ago))
    newer = client.post(url, headers=clinician).json()
    assert sorted(p.name for p in folder.iterdir()) == [f"{newer['id']}.npz", f"{newer['id']}.png"]


def test_an_xarm_has_no_depth_camera_driver_yet(
    client: TestClient, state: AppState, admin: dict[str, str], clinician: dict[str, str]
) -> None:
    xarm = client.post("/api/v1/robots", json={"name": "arm-1", "kind": "xarm", "address": "10.0.0.5"}, headers=admin)
    assert xarm.status_code == 201, xarm.text
    response = client.post(f"/api/v1/robots/{xarm.json()['id']}/depth-snapshots", headers=clinician)
    assert response.status_code == 409
    assert "no depth camera driver for kind xarm yet" in response.json()["detail"]
    assert not (state.store.root / "depth-snapshots").exists()


def test_marks_become_the_region_the_worker_is_given(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str], stored: dict[str, list[float]]
) -> None:
    marks = {"snapshot_id": SNAPSHOT_ID, "start_px": stored["L5"], "end_px": stored["T1"]}
    scan_id = create_scan(client, seeded, clinician, region_marks=marks)
    events = client.get(f"/api/v1/scans/{scan_id}", headers=clinician).json()["events"]
    marked = next(e for e in events if "region" in e["data"])
    assert marked["message"].startswith("scan region L5–T1 (") and f"depth image {SNAPSHOT_ID}" in marked["message"]
    region = marked["data"]["region"]
    assert (
        region["marked_by"].startswith("clinician-")
        and 300 < np.linalg.norm(np.subtract(region["end_world_m"], region["start_world_m"])[:2]) * 1e3 < 600
    )
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician).status_code == 200
    scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
    assert scan["state"] == "done", scan
    assert scan["report"]["region"] == region  # what the job was handed: the person's marks


def test_without_marks_the_job_marks_the_region_itself(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician).status_code == 200
    scan = wait_for_state(client, scan_id, clinician, ("done", "aborted"))
    assert scan["state"] == "done" and scan["report"]["region"] is None  # the simulated technician's, in a scan job


@pytest.mark.parametrize(
    ("change", "field", "needle"),
    [
        ({"snapshot_id": "f" * 32}, "region_marks.snapshot_id", "no depth image with that id was taken on robot"),
        ({"start_level": "T1", "end_level": "L5"}, "region_marks.start_level", "the start must be the lower"),
        ({"end_px": "L3"}, "region_marks.end_px", "a scan region must be 60–750 mm long"),
        ({"end_px": [5.0, 470.0]}, "region_marks.end_px", "no depth there (nothing seen within 2 px of the click)"),
        ({"start_px": [700.0, 10.0]}, "region_marks.start_px", "outside the 640 × 480 depth image"),
    ],
)
def test_bad_marks_are_refused_naming_the_field_and_no_scan_is_written(
    client: TestClient,
    seeded: dict[str, int],
    clinician: dict[str, str],
    stored: dict[str, list[float]],
    change: dict[str, Any],
    field: str,
    needle: str,
) -> None:
    marks = {"snapshot_id": SNAPSHOT_ID, "start_px": stored["L5"], "end_px": stored["T1"], **change}
    if marks["end_px"] == "L3":
        marks["end_px"] = stored["L3"]  # 55 mm above the start: too short
    body = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]}
    response = client.post("/api/v1/scans", json={**body, "region_marks": marks}, headers=clinician)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(f"{field}=") and needle in detail, detail
    assert client.get("/api/v1/scans", headers=clinician).json()["total"] == 0
