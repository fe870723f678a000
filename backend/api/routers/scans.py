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
    LiveWatcher,
    Offset,
    ReportReader,
    ScanOperator,
    ScanReader,
    SessionDep,
    StateDep,
)
from backend.api.state import AppState
from backend.db.tables import FINAL_SCAN_STATES, ScanState, User
from backend.exports import dicom_instances, pdf
from backend.schemas.common import MAX_ID, Page, UtcTimestamp
from backend.schemas.scans import ScanArtifactPublic, ScanCommand, ScanCreate, ScanPublic, ScanSummary
from backend.services import audit, scan_runner, scans
from backend.services.telemetry import END, Subscription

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
    """Validate everything (patient, force within the ceiling, approved gains, robot, the marked region) before
    anything moves."""
    return scans.create(
        db, body, by, ceiling_n=app.settings.force_ceiling_n, job=app.settings.worker.scan_job, store=app.store
    )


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
async def telemetry(websocket: WebSocket, scan_id: IdPath, user: LiveWatcher, app: StateDep) -> None:
    """Live telemetry (JSON messages: ``telemetry``, ``state``, ``safety``, ``frame``, finally ``end``).

    Authentication as for every route (``backend.api.deps``): ``?ticket=`` from ``POST /auth/ws-ticket`` (browsers)
    or a bearer header. Refusals close the socket with 4401 (not signed in), 4403 (role), 4404 (unknown scan),
    4422 (bad id). A scan that has already ended gets its ``end`` message at once."""
    sub = app.hub.subscribe(scan_id)  # before reading the state: an end between the two is then not missed
    try:
        ended = await run_in_threadpool(_open_watch, app, user, scan_id)
        await websocket.accept()
        if ended is not None:
            await websocket.send_json(ended)
            await websocket.close()
            return
        await _stream(websocket, sub)
    finally:
        app.hub.unsubscribe(sub)


def _open_watch(app: AppState, user: User, scan_id: int) -> dict[str, object] | None:
    """Audit the watch; the scan's ``end`` message when it is already over (404 when it does not exist)."""
    with app.sessions() as db:
        scan = scans.load(db, scan_id)
        audit.record_read(db, user, "scan_telemetry", scan_id)
        if scan.state in FINAL_SCAN_STATES:
            return {"type": END, "scan_id": scan_id, "state": scan.state.value, "reason": scan.abort_reason}
    return None


async def _stream(websocket: WebSocket, sub: Subscription) -> None:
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
