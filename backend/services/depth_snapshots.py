"""Depth snapshots: one depth image of the patient on a robot's table, for a person to mark the scan region on.

A snapshot is two files in the artifact store, ``depth-snapshots/<robot id>/<id>.npz`` (the depth [m], the camera's
intrinsics and extrinsic: what a click is deprojected with) and ``<id>.png`` (what the console shows), not a database
row: it is needed only until the region is marked, and the scan keeps the region itself (in its events and its
worker's parameters). The marks are turned into a region before the scan's row is written, so bad marks leave
nothing behind.
"""

from __future__ import annotations

import io
import threading
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.tables import Robot, User
from backend.errors import Conflict, InvalidInput, NotFound
from backend.schemas.depth_snapshots import DepthSnapshotPublic, RegionMarks
from backend.services import audit, robots
from backend.settings import WorkerSettings
from controller.errors import ControllerError
from controller.sensing.marks import DepthSnapshot, MarkRefused, region_from_marks
from controller.sensing.region import ScanRegion

if TYPE_CHECKING:
    from controller.worker.rig import RobotRecord

FOLDER = "depth-snapshots"
# Snapshots older than this are removed when the robot's next one is taken: the marks are made minutes after the
# image, and a scan keeps its region (not the image) once created.
KEEP_S = 24 * 3600.0
# One render at a time: PyBullet's software renderer is not documented as thread-safe, and a render keeps a core busy
# for about a second (two at once would starve a running scan's worker on a 2-core machine).
_RENDERING = threading.Lock()


class NoDepthCamera(Conflict):
    """The robot's set-up gives no depth image (no driver for its kind yet, or no patient on the sim table)."""

    code = "no_depth_camera"


def take(db: Session, store: ArtifactStore, worker: WorkerSettings, robot_id: int, by: User) -> DepthSnapshotPublic:
    """Render one depth image on ``robot_id``'s table and keep it (blocks ~1 s: run it off the event loop)."""
    from controller.worker.rig import depth_snapshot  # loads the simulator: only when a snapshot is asked for

    robot = robots.load(db, robot_id)
    record = _record(robot)
    db.rollback()  # no transaction stays open through the render
    try:
        with _RENDERING:
            snapshot = depth_snapshot(record, phantom_dir=_phantom_dir(worker), world=worker.job_params.get("world"))
    except ControllerError as error:
        raise NoDepthCamera(f"robot {record.name!r}: {error}") from error
    taken_at = utcnow()
    _prune(store, robot_id)
    snapshot_id = uuid.uuid4().hex
    name = f"{FOLDER}/{robot_id}/{snapshot_id}"
    store.put(f"{name}.npz", snapshot.to_npz())  # the depth first: a PNG without it would show marks that can't be used
    store.put(f"{name}.png", _png(snapshot))
    audit.record(db, by, "create", "depth_snapshot", snapshot_id, {"robot_id": robot_id, "camera": snapshot.camera})
    db.commit()
    return DepthSnapshotPublic(
        id=snapshot_id,
        robot_id=robot_id,
        width=snapshot.width_px,
        height=snapshot.height_px,
        camera=snapshot.camera,
        taken_at=taken_at,
    )


def png(store: ArtifactStore, robot_id: int, snapshot_id: str) -> bytes:
    """The snapshot as the console shows it (near = bright)."""
    path = store.path(f"{FOLDER}/{robot_id}/{snapshot_id}.png")
    if not path.is_file():
        raise NotFound(f"depth snapshot of robot {robot_id}", snapshot_id)
    return path.read_bytes()


def region_of(store: ArtifactStore, robot_id: int, marks: RegionMarks, by: User) -> ScanRegion:
    """The region of the marks on one of ``robot_id``'s snapshots; 422 naming the mark that is wrong."""
    path = store.path(f"{FOLDER}/{robot_id}/{marks.snapshot_id}.npz")
    if not path.is_file():
        raise InvalidInput(
            "region_marks.snapshot_id",
            marks.snapshot_id,
            f"no depth image with that id was taken on robot {robot_id}; take one (POST /api/v1/robots/{robot_id}/"
            "depth-snapshots) and mark the region on it",
        )
    snapshot = DepthSnapshot.from_npz(path.read_bytes())
    try:
        return region_from_marks(
            snapshot,
            marks.start_px,
            marks.end_px,
            marks.start_level,
            marks.end_level,
            marked_by=f"{by.username} (console, depth image {marks.snapshot_id})",
        )
    except MarkRefused as refused:
        value = list(refused.value) if isinstance(refused.value, tuple) else refused.value
        raise InvalidInput(f"region_marks.{refused.field}", value, refused.reason) from refused


def _prune(store: ArtifactStore, robot_id: int) -> None:
    folder = store.path(f"{FOLDER}/{robot_id}")
    if not folder.is_dir():
        return
    oldest_kept = time.time() - KEEP_S
    for path in folder.iterdir():
        try:
            if path.stat().st_mtime < oldest_kept:
                path.unlink()
        except FileNotFoundError:
            pass  # removed meanwhile by another request's pruning


def _record(robot: Robot) -> RobotRecord:
    from controller.worker.rig import RobotRecord

    return RobotRecord(robot.kind.value, robot.name, robot.address, dict(robot.calibration or {}))


def _phantom_dir(worker: WorkerSettings) -> Path | None:
    folder = worker.job_params.get("phantom_dir")
    return Path(folder) if folder else None


def _png(snapshot: DepthSnapshot) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(snapshot.colourised_rgb(), mode="RGB").save(buffer, format="PNG")
    return buffer.getvalue()
