"""Export jobs: a finished scan sent to the archive, retried in the background until the archive has every object.

- ``request_export`` records a job (``pending``) and wakes the sender; the scan's own data is only read.
- The sender (:class:`ExportSender`, a thread of the app) claims a due job (``pending`` → ``sending`` in one
  conditional UPDATE, so two senders never take the same job), builds the scan's current objects
  (:func:`backend.exports.dicom_instances.scan_objects`), sends only those not yet stored in that archive
  (``export_items``), and records each instance the archive confirmed as it comes back.
- The archive down or busy (:class:`ArchiveUnavailable`): the job goes back to ``pending`` with
  ``next_attempt_at`` after an exponential back-off (``retry_base_s`` doubling up to ``retry_max_s``), until
  ``max_attempts``; the archive refusing an object (:class:`ArchiveRejected`) or an object that cannot be built:
  ``failed`` with the reason, once the other objects have been tried. Objects go one a request, so what the archive
  took is recorded whatever happens to the rest. Either way the reason is on the job, the result page shows it,
  and a person can retry (``retry``).
- A newer version of an object that was already stored supersedes it: the archive gets the new instance, and
  a Key Object Selection "rejection note" (IHE IOCM, DCM 113001 "Rejected for Quality Reasons") naming the old one.
- After a restart, jobs left ``sending`` go back to ``pending``: instances already confirmed are not sent again.
"""

from __future__ import annotations

import datetime as dt
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from backend.archive.dicomweb import DicomWebArchive
from backend.archive.rejection import rejection_note
from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.engine import session_scope
from backend.db.tables import DicomInstance, ExportItem, ExportJob, ScanState, User
from backend.errors import ArchiveNotConfigured, ArchiveRejected, ArchiveUnavailable, BackendError, Conflict, NotFound
from backend.exports import dicom_instances
from backend.services import audit, scans
from backend.settings import Settings

log = logging.getLogger(__name__)

PENDING, SENDING, SENT, FAILED = "pending", "sending", "sent", "failed"


def _target(settings: Settings) -> str:
    url = settings.archive.dicomweb_url
    if url is None:
        raise ArchiveNotConfigured(
            "no archive is configured: set SONOSPINE_ARCHIVE__DICOMWEB_URL to the archive's DICOMweb base URL"
        )
    return url.rstrip("/")


def request_export(db: Session, scan_id: int, by: User, settings: Settings) -> ExportJob:
    """A new export job for a finished scan (or the scan's open one, if it has one for this archive)."""
    target = _target(settings)
    scan = scans.load(db, scan_id)
    if scan.state != ScanState.done:
        raise Conflict(f"scan {scan_id} is {scan.state.value}; only a finished ('done') scan can be archived")
    open_job = db.scalar(
        select(ExportJob).where(
            ExportJob.scan_id == scan_id, ExportJob.target == target, ExportJob.state.in_((PENDING, SENDING))
        )
    )
    if open_job is not None:
        return open_job
    job = ExportJob(scan_id=scan_id, target=target, state=PENDING, next_attempt_at=utcnow(), created_by_id=by.id)
    db.add(job)
    db.flush()
    audit.record(db, by, "create", "export_job", job.id, {"scan_id": scan_id, "target": target})
    db.commit()
    return job


def retry(db: Session, job_id: int, by: User) -> ExportJob:
    job = db.get(ExportJob, job_id)
    if job is None:
        raise NotFound("export job", job_id)
    if job.state in (SENT, SENDING):
        raise Conflict(f"export job {job_id} is {job.state}; only a pending or failed export can be retried")
    job.state, job.next_attempt_at, job.attempts = PENDING, utcnow(), 0
    audit.record(db, by, "retry", "export_job", job.id, {"scan_id": job.scan_id})
    db.commit()
    return job


def jobs_of(db: Session, scan_id: int) -> list[ExportJob]:
    scans.load(db, scan_id)
    return list(db.scalars(select(ExportJob).where(ExportJob.scan_id == scan_id).order_by(ExportJob.id)).all())


def stored_items(db: Session, job_id: int) -> list[tuple[ExportItem, DicomInstance]]:
    rows = db.execute(
        select(ExportItem, DicomInstance)
        .join(DicomInstance, DicomInstance.id == ExportItem.instance_id)
        .where(ExportItem.job_id == job_id)
        .order_by(ExportItem.id)
    ).all()
    return [(item, instance) for item, instance in rows]


def recover_after_restart(db: Session) -> int:
    result = db.execute(
        update(ExportJob).where(ExportJob.state == SENDING).values(state=PENDING, next_attempt_at=utcnow())
    )
    db.commit()
    return int(result.rowcount or 0)  # type: ignore[attr-defined]


def _claim(db: Session, now: dt.datetime) -> ExportJob | None:
    for job_id in db.scalars(
        select(ExportJob.id)
        .where(ExportJob.state == PENDING, ExportJob.next_attempt_at <= now)
        .order_by(ExportJob.next_attempt_at)
        .limit(5)
    ).all():
        claimed = db.execute(
            update(ExportJob).where(ExportJob.id == job_id, ExportJob.state == PENDING).values(state=SENDING)
        )
        db.commit()
        if claimed.rowcount == 1:  # type: ignore[attr-defined]
            return db.get(ExportJob, job_id)
    return None


def _stored_at(db: Session, target: str) -> set[int]:
    return set(db.scalars(select(ExportItem.instance_id).where(ExportItem.target == target)).all())


def _superseded_stored(db: Session, scan_id: int, target: str) -> list[DicomInstance]:
    """Instances of the scan stored in this archive that newer versions have replaced."""
    stored = _stored_at(db, target)
    rows = db.scalars(
        select(DicomInstance).where(
            DicomInstance.scan_id == scan_id,
            DicomInstance.superseded_by_id.is_not(None),
            DicomInstance.kind != "rejection",
        )
    ).all()
    return [r for r in rows if r.id in stored]


def _backoff_s(settings: Settings, attempts: int) -> float:
    return float(min(settings.archive.retry_max_s, settings.archive.retry_base_s * 2 ** max(attempts - 1, 0)))


def attempt(db: Session, job: ExportJob, store: ArtifactStore, settings: Settings) -> ExportJob:
    """One try at a claimed job (state ``sending``); leaves it ``sent``, ``pending`` (retry later) or ``failed``."""
    job.attempts += 1
    db.commit()
    try:
        objects = dicom_instances.scan_objects(db, store, job.scan_id, settings.dicom)
        db.commit()  # the instances' identities are kept whatever the archive says
        archive = DicomWebArchive(settings.archive, job.target)  # the archive the job was made for
        already = _stored_at(db, job.target)
        outgoing = [o for o in objects if o.instance.id not in already]
        for old in _superseded_stored(db, job.scan_id, job.target):
            note = rejection_note(db, store, job.scan_id, old, settings.dicom)
            if note.instance.id not in already:
                outgoing.append(note)
        db.commit()
        refused = []
        for o in outgoing:  # one object a request: what the archive took is kept whatever happens to the rest
            try:
                outcome = archive.store([o.dataset])
            except ArchiveRejected as exc:
                refused.append(f"{o.kind}: {exc.message}")
                continue
            if o.instance.sop_instance_uid in outcome.stored:
                db.add(ExportItem(job_id=job.id, instance_id=o.instance.id, target=job.target))
                db.commit()
            else:
                why = outcome.failed.get(o.instance.sop_instance_uid, "not confirmed in the archive's answer")
                refused.append(f"{o.kind}: {why}")
        if refused:
            raise ArchiveRejected(f"the archive refused {'; '.join(refused)}")
        job.state, job.sent_at, job.last_error, job.next_attempt_at = SENT, utcnow(), None, None
    except ArchiveUnavailable as exc:
        db.rollback()
        job.last_error = exc.message
        if job.attempts >= settings.archive.max_attempts:
            job.state, job.next_attempt_at = FAILED, None
        else:
            job.state = PENDING
            job.next_attempt_at = utcnow() + dt.timedelta(seconds=_backoff_s(settings, job.attempts))
    except BackendError as exc:  # refused by the archive, or the scan cannot be exported (no pixel spacing, ...)
        db.rollback()
        job.state, job.last_error, job.next_attempt_at = FAILED, exc.message, None
    db.commit()
    return job


@dataclass
class ExportSender:
    """The background sender: wakes every ``poll_s`` (or when told) and works through the due jobs."""

    sessions: sessionmaker[Session]
    store: ArtifactStore
    settings: Settings
    on_attempt: Callable[[ExportJob], None] | None = None

    def __post_init__(self) -> None:
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        with session_scope(self.sessions) as db:
            recovered = recover_after_restart(db)
        if recovered:
            log.warning("%d export jobs were being sent when the backend stopped; they will be sent again", recovered)
        self._thread = threading.Thread(target=self._run, name="archive-export", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30)

    def run_due(self) -> int:
        """Send every job that is due now; returns how many were tried."""
        tried = 0
        while not self._stop.is_set():
            with self.sessions() as db:
                job = _claim(db, utcnow())
                if job is None:
                    return tried
                attempt(db, job, self.store, self.settings)
                tried += 1
                if self.on_attempt is not None:
                    self.on_attempt(job)
        return tried

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.run_due()
            except Exception:  # the sender must outlive any one bad job; the job keeps its state
                log.exception("archive export sender")
            self._wake.wait(self.settings.archive.poll_s)
            self._wake.clear()
