"""The hospital's archive: send a finished scan (an export job, retried until stored), see its exports, and pull
the day's worklist from the archive to start a scan from an order."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Query
from starlette.concurrency import run_in_threadpool

from backend.api.deps import IdPath, ReportReader, ScanOperator, SessionDep, StateDep
from backend.archive import exports, worklist, worklist_import
from backend.db.tables import ExportJob
from backend.schemas.archive import (
    ExportJobPublic,
    StoredInstancePublic,
    WorklistEntryPublic,
    WorklistPatient,
    WorklistSelection,
)
from backend.services import audit

router = APIRouter(tags=["archive"])


def _public(db: SessionDep, job: ExportJob) -> ExportJobPublic:
    stored = [
        StoredInstancePublic(
            kind=instance.kind,
            sop_class_uid=instance.sop_class_uid,
            sop_instance_uid=instance.sop_instance_uid,
            stored_at=item.stored_at,
        )
        for item, instance in exports.stored_items(db, job.id)
    ]
    return ExportJobPublic.model_validate(job).model_copy(update={"stored": stored})


@router.post("/scans/{scan_id}/export/archive", response_model=ExportJobPublic, status_code=202)
def export_to_archive(scan_id: IdPath, db: SessionDep, by: ScanOperator, app: StateDep) -> ExportJobPublic:
    """Send the finished scan's DICOM objects (coronal image, sweep, TID 1500 SR) to the archive by STOW-RS.
    Answers at once with the job; the sender stores the objects and retries while the archive is away."""
    job = exports.request_export(db, scan_id, by, app.settings)
    app.export_sender.wake()
    return _public(db, job)


@router.get("/scans/{scan_id}/exports", response_model=list[ExportJobPublic])
def list_exports(scan_id: IdPath, db: SessionDep, by: ReportReader) -> list[ExportJobPublic]:
    """The scan's archive exports: state, attempts, the last error, and each instance the archive confirmed."""
    return [_public(db, job) for job in exports.jobs_of(db, scan_id)]


@router.post("/exports/{job_id}/retry", response_model=ExportJobPublic, status_code=202)
def retry_export(job_id: IdPath, db: SessionDep, by: ScanOperator, app: StateDep) -> ExportJobPublic:
    job = exports.retry(db, job_id, by)
    app.export_sender.wake()
    return _public(db, job)


@router.get("/modality-worklist", response_model=list[WorklistEntryPublic])
async def get_worklist(
    app: StateDep,
    by: ScanOperator,
    date: Annotated[dt.date | None, Query(description="scheduled date (default: today, UTC)")] = None,
) -> list[WorklistEntryPublic]:
    """The scheduled exams of a day from the archive's Modality Worklist (C-FIND)."""
    day = date or dt.datetime.now(dt.UTC).date()
    entries = await run_in_threadpool(worklist.find, app.settings.archive, day)
    return [WorklistEntryPublic(**e.to_json()) for e in entries]


@router.post("/modality-worklist/patient", response_model=WorklistPatient)
def patient_from_worklist(body: WorklistSelection, db: SessionDep, by: ScanOperator) -> WorklistPatient:
    """The patient of a worklist entry, matched by patient ID (MRN) or created from the entry; the order's
    accession number and study UID come back for the scan to carry."""
    entry = worklist.WorklistEntry(**body.entry.model_dump())
    patient_id, created = worklist_import.patient_for(db, entry, by)
    audit.record_read(db, by, "worklist_entry", entry.accession_number or entry.patient_id)
    return WorklistPatient(
        patient_id=patient_id,
        created=created,
        accession_number=entry.accession_number,
        study_instance_uid=entry.study_instance_uid,
        requested_procedure_id=entry.requested_procedure_id,
    )
