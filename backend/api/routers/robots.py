from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Path, Query, Response
from starlette.concurrency import run_in_threadpool

from backend.api.deps import (
    IdPath,
    Limit,
    Offset,
    RobotAcknowledger,
    RobotEditor,
    RobotReader,
    RobotStopper,
    ScanOperator,
    SessionDep,
    StateDep,
)
from backend.api.strict_query import known_query
from backend.db.tables import CalibrationKind
from backend.schemas.calibrations import CALIBRATION_DOCUMENT_EXAMPLE, RobotCalibrationPublic
from backend.schemas.common import Page
from backend.schemas.depth_snapshots import SNAPSHOT_ID_PATTERN, DepthSnapshotPublic
from backend.schemas.robots import (
    RobotAcknowledge,
    RobotCreate,
    RobotPublic,
    RobotStopResult,
    RobotUpdate,
    check_address,
)
from backend.services import calibrations, depth_snapshots, robot_stop, robots, stop_latch

router = APIRouter(prefix="/robots", tags=["robots"])


@router.get("", response_model=Page[RobotPublic])
def list_robots(db: SessionDep, _: RobotReader, limit: Limit = 100, offset: Offset = 0) -> Page[RobotPublic]:
    return robots.list_robots(db, limit=limit, offset=offset)


@router.post("", response_model=RobotPublic, status_code=201)
def create_robot(body: RobotCreate, db: SessionDep, by: RobotEditor, state: StateDep) -> RobotPublic:
    if body.address is not None:
        check_address(body.address, state.settings.xarm_networks)
    return robots.create(db, body, by)


@router.get("/{robot_id}", response_model=RobotPublic)
def get_robot(robot_id: IdPath, db: SessionDep, _: RobotReader) -> RobotPublic:
    return robots.public(db, robots.load(db, robot_id))


@router.patch("/{robot_id}", response_model=RobotPublic)
def update_robot(robot_id: IdPath, body: RobotUpdate, db: SessionDep, by: RobotEditor, state: StateDep) -> RobotPublic:
    if body.address is not None:
        check_address(body.address, state.settings.xarm_networks)
    return robots.update(db, robot_id, body, by)


@router.delete("/{robot_id}", status_code=204)
def delete_robot(robot_id: IdPath, db: SessionDep, by: RobotEditor) -> Response:
    robots.delete(db, robot_id, by)
    return Response(status_code=204)


@router.post("/{robot_id}/stop", response_model=RobotStopResult, status_code=202)
async def stop_robot(robot_id: IdPath, claims: RobotStopper, state: StateDep) -> RobotStopResult:
    """Controlled stop of whatever the robot is doing. Always accepted.

    Runs on the event loop (not the thread pool, which may be busy) and reaches the worker before any database
    access; the record of it is written afterwards. This is not the hardware emergency stop.
    """
    reached_scan = state.supervisor.stop_robot(robot_id, f"robot stop requested (user {claims.user_id})")
    return await run_in_threadpool(robot_stop.record, state, robot_id, claims, reached_scan)


@router.post("/{robot_id}/acknowledge", response_model=RobotPublic)
def acknowledge_stop(
    robot_id: IdPath, db: SessionDep, by: RobotAcknowledger, body: RobotAcknowledge | None = None
) -> RobotPublic:
    """Release a latched stop once a person has checked the robot and the patient. Nothing starts moving;
    409 if the robot is not stopped."""
    return stop_latch.acknowledge(db, robot_id, body or RobotAcknowledge(), by)


@router.post("/{robot_id}/calibrations", response_model=RobotCalibrationPublic, status_code=201)
def submit_calibration(
    robot_id: IdPath,
    document: Annotated[
        dict[str, Any],
        Body(
            description="a sonospine.calibration/1 document of this robot, as `sonospine calibrate` writes it",
            examples=[CALIBRATION_DOCUMENT_EXAMPLE],
        ),
    ],
    db: SessionDep,
    by: RobotEditor,
) -> RobotCalibrationPublic:
    """Store a probe or camera calibration as the next version of its kind; the robot's scans use it from now on.

    422 (nothing stored) for another robot's document, a wrong schema or kind, or values outside what is possible;
    409 while the robot is scanning or teaching."""
    return calibrations.submit(db, robot_id, document, by)


@router.get(
    "/{robot_id}/calibrations",
    response_model=Page[RobotCalibrationPublic],
    dependencies=[Depends(known_query("kind", "limit", "offset"))],
)
def list_calibrations(
    robot_id: IdPath,
    db: SessionDep,
    _: RobotReader,
    kind: Annotated[CalibrationKind | None, Query(description="only this kind")] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[RobotCalibrationPublic]:
    """The robot's calibration history, newest first; older versions are never changed."""
    return calibrations.history(db, robot_id, kind=kind, limit=limit, offset=offset)


@router.post("/{robot_id}/depth-snapshots", response_model=DepthSnapshotPublic, status_code=201)
def take_depth_snapshot(robot_id: IdPath, db: SessionDep, by: ScanOperator, state: StateDep) -> DepthSnapshotPublic:
    """One depth image of the patient on the robot's table, to click the scan region on (``region_marks`` of a
    new scan). 409 if the robot's set-up has no depth camera driver yet. Takes about a second (rendered here)."""
    return depth_snapshots.take(db, state.store, state.settings.worker, robot_id, by)


@router.get(
    "/{robot_id}/depth-snapshots/{snapshot_id}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "the depth image, near = bright"}},
)
def get_depth_snapshot_png(
    robot_id: IdPath,
    snapshot_id: Annotated[str, Path(pattern=SNAPSHOT_ID_PATTERN)],
    _: ScanOperator,
    state: StateDep,
) -> Response:
    return Response(depth_snapshots.png(state.store, robot_id, snapshot_id), media_type="image/png")
