from __future__ import annotations

import asyncio
import contextlib
from typing import Annotated

from fastapi import APIRouter, Path, Query, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, Response
from starlette.concurrency import run_in_threadpool

from backend.api.deps import (
    IdPath,
    Limit,
    Offset,
    ReportReader,
    ScanOperator,
    ScanReader,
    SessionDep,
    StateDep,
)
from backend.api.state import AppState
from backend.db.tables import Role, ScanState, User
from backend.errors import BackendError, Forbidden, Unauthorized
from backend.exports import dicom_instances, pdf
from backend.schemas.common import MAX_ID, Page, UtcTimestamp
from backend.schemas.scans import ScanArtifactPublic, ScanCommand, ScanCreate, ScanPublic, ScanSummary
from backend.security import read_token
from backend.services import audit, scan_runner, scans
from backend.services.telemetry import END

router = APIRouter(prefix="/scans", tags=["scans"])


@router.get("", response_model=Page[ScanSummary])
def list_scans(
    db: SessionDep,
    by: ScanReader,
    patient_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    robot_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    state: ScanState | None = None,
    since: UtcTimestamp | None = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Response:
    """Newest first. (Serialised here, once: the list is the console's busiest read.)"""
    page = scans.list_scans(
        db, by, limit=limit, offset=offset, patient_id=patient_id, robot_id=robot_id, state=state, since=since
    )
    return Response(page.json(), media_type="application/json")


@router.post("", response_model=ScanPublic, status_code=201)
def create_scan(body: ScanCreate, db: SessionDep, by: ScanOperator, app: StateDep) -> ScanPublic:
    """Validate everything (patient, force within the ceiling, approved gains, robot) before anything moves."""
    return scans.create(db, body, by, ceiling_n=app.settings.force_ceiling_n, job=app.settings.worker.scan_job)


@router.get("/{scan_id}", response_model=ScanPublic)
def get_scan(scan_id: IdPath, db: SessionDep, by: ScanReader) -> ScanPublic:
    return scans.get(db, scan_id, by)


@router.post("/{scan_id}/start", response_model=ScanPublic)
def start_scan(scan_id: IdPath, db: SessionDep, by: ScanOperator, app: StateDep) -> ScanPublic:
    return scan_runner.start(app, db, scan_id, by)


@router.post("/{scan_id}/stop", response_model=ScanPublic)
def stop_scan(
    scan_id: IdPath, db: SessionDep, by: ScanOperator, app: StateDep, body: ScanCommand | None = None
) -> ScanPublic:
    """Controlled stop: the probe lifts off and retracts; the scan ends ``done`` with what was recorded."""
    return scan_runner.stop(app, db, scan_id, by, abort=False, reason=body.reason if body else None)


@router.post("/{scan_id}/abort", response_model=ScanPublic)
def abort_scan(
    scan_id: IdPath, db: SessionDep, by: ScanOperator, app: StateDep, body: ScanCommand | None = None
) -> ScanPublic:
    """Stop now (still lift-off and retract) and record the scan as ``aborted``."""
    return scan_runner.stop(app, db, scan_id, by, abort=True, reason=body.reason if body else None)


@router.get("/{scan_id}/artifacts", response_model=list[ScanArtifactPublic])
def list_artifacts(scan_id: IdPath, db: SessionDep, by: ScanOperator) -> list[ScanArtifactPublic]:
    return scans.public(db, scan_id).artifacts


@router.get(
    "/{scan_id}/artifacts/{name}",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def get_artifact(
    scan_id: IdPath,
    name: Annotated[str, Path(max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")],
    db: SessionDep,
    by: ScanOperator,
    app: StateDep,
) -> FileResponse:
    row = scans.artifact(db, scan_id, name)
    audit.record_read(db, by, "scan_artifact", scan_id, name=name)
    return FileResponse(app.store.path(row.relpath), media_type=row.media_type, filename=row.name)


@router.get("/{scan_id}/coronal.png", response_class=FileResponse, responses={200: {"content": {"image/png": {}}}})
def get_coronal(scan_id: IdPath, db: SessionDep, by: ReportReader, app: StateDep) -> FileResponse:
    row = scans.artifact(db, scan_id, "coronal.png")
    audit.record_read(db, by, "scan_artifact", scan_id, name="coronal.png")
    return FileResponse(app.store.path(row.relpath), media_type="image/png")


@router.get(
    "/{scan_id}/export/dicom",
    response_class=Response,
    responses={200: {"content": {"application/dicom": {}}}},
)
def export_dicom(scan_id: IdPath, db: SessionDep, by: ReportReader, app: StateDep) -> Response:
    """The coronal image as DICOM Secondary Capture, with pixel spacing and the measured angles."""
    data = dicom_instances.export_coronal(db, app.store, scan_id, app.settings.dicom)
    audit.record_read(db, by, "scan_export", scan_id, format="dicom")
    return Response(
        data,
        media_type="application/dicom",
        headers={"Content-Disposition": f'attachment; filename="scan-{scan_id}.dcm"'},
    )


@router.get(
    "/{scan_id}/export/pdf",
    response_class=Response,
    responses={200: {"content": {"application/pdf": {}}}},
)
def export_pdf(scan_id: IdPath, db: SessionDep, by: ReportReader, app: StateDep) -> Response:
    """The ended scan as a one-page PDF report: patient, scan, coronal image with the curves, angles, safety events."""
    data = pdf.export_scan_pdf(db, app.store, scan_id)
    audit.record_read(db, by, "scan_export", scan_id, format="pdf")
    return Response(
        data,
        media_type="application/pdf",
        headers={"Content-Disposition": f'attachment; filename="scan-{scan_id}.pdf"'},
    )


@router.websocket("/{scan_id}/telemetry")
async def telemetry(websocket: WebSocket, scan_id: int, token: str | None = None) -> None:
    """Live telemetry (JSON messages: ``telemetry``, ``state``, ``safety``, finally ``end``). Auth: ``?token=``."""
    app: AppState = websocket.app.state.sonospine
    try:
        if not 1 <= scan_id <= MAX_ID:
            raise Forbidden(f"scan id {scan_id} is out of range")
        await run_in_threadpool(_authorize_watch, app, token, scan_id)
    except BackendError as e:
        await websocket.close(code=4401 if e.status_code == 401 else 4403 if e.status_code == 403 else 4404)
        return
    await websocket.accept()
    sub = app.hub.subscribe(scan_id)
    receiver = asyncio.create_task(_drain(websocket))
    try:
        while True:
            getter = asyncio.create_task(sub.queue.get())
            finished, _ = await asyncio.wait({getter, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if receiver in finished:
                getter.cancel()
                return
            message = getter.result()
            await websocket.send_json(message)
            if message.get("type") == END:
                await websocket.close()
                return
    except WebSocketDisconnect:
        return
    finally:
        app.hub.unsubscribe(sub)
        receiver.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await receiver


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a disconnect is noticed at once."""
    with contextlib.suppress(WebSocketDisconnect):
        while True:
            await websocket.receive_text()


@router.get(
    "/{scan_id}/export/dicom-sr",
    response_class=Response,
    responses={200: {"content": {"application/dicom": {}}}},
)
def export_dicom_sr(scan_id: IdPath, db: SessionDep, by: ReportReader, app: StateDep) -> Response:
    """The measurements as a TID 1500 SR (SNOMED CT 285285000 Cobb angle, one group per curve) that references the
    Secondary Capture image."""
    data = dicom_instances.export_measurement_report(db, app.store, scan_id, app.settings.dicom)
    audit.record_read(db, by, "scan_export", scan_id, format="dicom-sr")
    return Response(
        data,
        media_type="application/dicom",
        headers={"Content-Disposition": f'attachment; filename="scan-{scan_id}-sr.dcm"'},
    )


def _authorize_watch(app: AppState, token: str | None, scan_id: int) -> None:
    if not token:
        raise Unauthorized("sign in first: pass ?token=<access token>")
    claims = read_token(token, app.signing_key)
    with app.sessions() as db:
        user = db.get(User, claims.user_id)
        if user is None or not user.is_active:
            raise Unauthorized("this account no longer exists or is deactivated")
        if user.role not in (Role.admin, Role.clinician):
            raise Forbidden(f"role {user.role.value!r} may not watch live scans; allowed roles: admin, clinician")
        scans.load(db, scan_id)
        audit.record_read(db, user, "scan_telemetry", scan_id)
