"""A scan's DICOM objects with their identities: the same content keeps its SOP Instance UID, changed content gets a
new one that supersedes the old.

Each object is built with a placeholder SOP Instance UID and hashed (its encoded bytes); the hash is compared with the
scan's current instance of that kind (``dicom_instances``). Equal: the stored UID is used again (exporting twice
gives the same object). Different, e.g. after the patient's name was corrected or the report re-measured: a new
UID under the configured root, a new row, and the old row marked ``superseded_by`` it. The series of a kind and
the study keep their UIDs across versions; the study UID is the worklist's when the scan was started from one.
A new SR names the SR it replaces in its Predecessor Documents Sequence.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from pydicom.dataset import Dataset
from pydicom.uid import UID
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.tables import DicomInstance, Patient, Scan
from backend.errors import Conflict
from backend.exports import dicom_sr
from backend.exports.dicom import (
    COMPREHENSIVE_SR,
    SECONDARY_CAPTURE,
    InstanceIdentity,
    StudyContext,
    build_secondary_capture,
    da,
    tm,
    to_bytes,
)
from backend.exports.dicom_uids import new_uid
from backend.exports.report import parse_report, png_pixel_spacing_mm, report_pixel_spacing_mm
from backend.services import scans
from backend.settings import DicomSettings

SERIES_NUMBER = {"coronal": 1, "sr": 2, "sweep": 3, "rejection": 4}
DRAFT_UID = "2.25.0"  # what a draft carries until its identity is known (the same for every draft: hashed alike)


@dataclass(frozen=True)
class ExportedObject:
    kind: str  # coronal | sr | sweep
    instance: DicomInstance
    dataset: Dataset
    data: bytes  # the Part 10 file


def _current(db: Session, scan_id: int, kind: str) -> DicomInstance | None:
    return db.scalar(
        select(DicomInstance)
        .where(DicomInstance.scan_id == scan_id, DicomInstance.kind == kind, DicomInstance.superseded_by_id.is_(None))
        .order_by(DicomInstance.id.desc())
        .limit(1)
    )


def _series_uid(db: Session, scan_id: int, kind: str, root: str) -> str:
    first = db.scalar(
        select(DicomInstance.series_instance_uid)
        .where(DicomInstance.scan_id == scan_id, DicomInstance.kind == kind)
        .order_by(DicomInstance.id)
        .limit(1)
    )
    return first or new_uid(root)


def study_uid(db: Session, scan: Scan, settings: DicomSettings) -> str:
    """The scan's study: the worklist's UID, else one made now and kept on the scan."""
    if scan.study_instance_uid is None:
        scan.study_instance_uid = new_uid(settings.uid_root)
        db.flush()
    return scan.study_instance_uid


def identity(db: Session, scan_id: int, kind: str, draft: Dataset, settings: DicomSettings) -> DicomInstance:
    """The instance for ``draft``'s content (built with ``DRAFT_UID``): the current instance of that
    kind if the content is unchanged, else a new one that supersedes it."""
    digest = hashlib.sha256(to_bytes(draft)).hexdigest()
    current = _current(db, scan_id, kind)
    if current is not None and current.content_sha256 == digest:
        return current
    instance = DicomInstance(
        scan_id=scan_id,
        kind=kind,
        sop_class_uid=str(draft.SOPClassUID),
        series_instance_uid=str(draft.SeriesInstanceUID),
        sop_instance_uid=new_uid(settings.uid_root),
        content_sha256=digest,
    )
    db.add(instance)
    db.flush()
    if current is not None:
        current.superseded_by_id, current.superseded_at = instance.id, utcnow()
        db.flush()
    return instance


def stamp(kind: str, ds: Dataset, instance: DicomInstance) -> ExportedObject:
    """``ds`` named as ``instance`` (its UID and creation time), encoded."""
    ds.SOPInstanceUID = instance.sop_instance_uid
    ds.file_meta.MediaStorageSOPInstanceUID = UID(instance.sop_instance_uid)
    ds.InstanceCreationDate, ds.InstanceCreationTime = da(instance.created_at), tm(instance.created_at)
    return ExportedObject(kind, instance, ds, to_bytes(ds))


def series_identity(db: Session, scan_id: int, kind: str, settings: DicomSettings) -> InstanceIdentity:
    return InstanceIdentity(_series_uid(db, scan_id, kind, settings.uid_root), SERIES_NUMBER[kind], DRAFT_UID)


def context(db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings) -> tuple[StudyContext, bytes]:
    scan = scans.load(db, scan_id, with_details=True)
    report = parse_report(scan_id, scan.report)
    if not report.has_result:
        assert report.completeness is not None
        raise Conflict(f"scan {scan_id} has no result to export as DICOM: {report.completeness.reason}")
    patient = db.get(Patient, scan.patient_id)
    assert patient is not None  # foreign key
    png = store.read(scans.artifact(db, scan_id, "coronal.png").relpath)
    return StudyContext(patient, scan, report, study_uid(db, scan, settings), settings), png


def coronal_image(db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings) -> ExportedObject:
    ctx, png = context(db, store, scan_id, settings)
    spacing = report_pixel_spacing_mm(ctx.report) or png_pixel_spacing_mm(png)
    if spacing is None:
        raise Conflict(
            f"scan {scan_id}: the coronal image's pixel spacing is unknown (neither report.coronal.pixel_spacing_mm "
            "nor the PNG's pHYs chunk gives it); DICOM export needs it"
        )
    ds = build_secondary_capture(ctx, series_identity(db, scan_id, "coronal", settings), png, spacing)
    return stamp("coronal", ds, identity(db, scan_id, "coronal", ds, settings))


def _previous(db: Session, scan_id: int, kind: str) -> list[Dataset]:
    """The instances of ``kind`` the current one replaced (for an SR's Predecessor Documents Sequence)."""
    study = scans.load(db, scan_id).study_instance_uid
    rows = db.scalars(
        select(DicomInstance)
        .where(
            DicomInstance.scan_id == scan_id, DicomInstance.kind == kind, DicomInstance.superseded_by_id.is_not(None)
        )
        .order_by(DicomInstance.id)
    ).all()
    out = []
    for row in rows:
        ref = Dataset()
        ref.StudyInstanceUID = study
        ref.SeriesInstanceUID, ref.SOPClassUID, ref.SOPInstanceUID = (
            row.series_instance_uid,
            row.sop_class_uid,
            row.sop_instance_uid,
        )
        out.append(ref)
    return out


def measurement_report(
    db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings, image: ExportedObject | None = None
) -> ExportedObject:
    """The TID 1500 SR of the scan; a new version names the ones it replaces (Predecessor Documents)."""
    ctx, _ = context(db, store, scan_id, settings)
    image = image or coronal_image(db, store, scan_id, settings)
    ident = series_identity(db, scan_id, "sr", settings)
    draft = dicom_sr.build_measurement_report(ctx, ident, image.dataset)  # the content, without its history
    instance = identity(db, scan_id, "sr", draft, settings)
    final = dicom_sr.build_measurement_report(ctx, ident, image.dataset, previous=_previous(db, scan_id, "sr"))
    return stamp("sr", final, instance)


def scan_objects(db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings) -> list[ExportedObject]:
    """Every object of the scan, current versions: the coronal image, the SR (and the sweep when it has frames)."""
    image = coronal_image(db, store, scan_id, settings)
    objects = [image, measurement_report(db, store, scan_id, settings, image)]
    from backend.exports import dicom_sweep

    sweep = dicom_sweep.sweep_object(db, store, scan_id, settings)
    if sweep is not None:
        objects.append(sweep)
    return objects


__all__ = [
    "COMPREHENSIVE_SR",
    "SECONDARY_CAPTURE",
    "ExportedObject",
    "coronal_image",
    "measurement_report",
    "scan_objects",
]


def export_coronal(db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings) -> bytes:
    """The coronal image's Part 10 file (for a download); the instance is recorded."""
    data = coronal_image(db, store, scan_id, settings).data
    db.commit()
    return data


def export_measurement_report(db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings) -> bytes:
    data = measurement_report(db, store, scan_id, settings).data
    db.commit()
    return data
