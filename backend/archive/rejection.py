"""Withdrawing superseded instances from the archive: an IHE IOCM rejection note.

A Key Object Selection Document titled DCM 113001 "Rejected for Quality Reasons" that names the old instance;
archives that implement IOCM hide what it names, and every reader can see that a newer version replaced it
(the new instance itself is stored beside it).
"""

from __future__ import annotations

import hashlib

import highdicom as hd
from pydicom.dataset import Dataset
from pydicom.sr.codedict import codes
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.tables import DicomInstance
from backend.exports import dicom_instances
from backend.exports.dicom import KEY_OBJECT_SELECTION, MANUFACTURER, StudyContext, patient_study_modules, to_bytes
from backend.exports.dicom_instances import ExportedObject
from backend.exports.dicom_uids import new_uid
from backend.settings import DicomSettings


def _reference(ctx: StudyContext, row: DicomInstance) -> Dataset:
    ds = Dataset()
    patient_study_modules(ds, ctx, modality="US")
    ds.SeriesInstanceUID, ds.SOPClassUID, ds.SOPInstanceUID = (
        row.series_instance_uid,
        row.sop_class_uid,
        row.sop_instance_uid,
    )
    return ds


def rejection_note(
    db: Session, store: ArtifactStore, scan_id: int, rejected: DicomInstance, settings: DicomSettings
) -> ExportedObject:
    """The rejection note for ``rejected`` (the same one again if it was made before)."""
    ctx, _ = dicom_instances.context(db, store, scan_id, settings)
    ident = dicom_instances.series_identity(db, scan_id, "rejection", settings)
    old = _reference(ctx, rejected)
    content = hd.ko.KeyObjectSelection(
        document_title=codes.DCM.RejectedForQualityReasons,
        referenced_objects=[old],
        description=f"superseded by a corrected version (SonoSpine scan {scan_id})",
    )
    draft = hd.ko.KeyObjectSelectionDocument(
        evidence=[old],
        content=content,
        series_instance_uid=ident.series_instance_uid,
        series_number=ident.series_number,
        sop_instance_uid=dicom_instances.DRAFT_UID,  # the instance's own UID is stamped on below
        instance_number=1,
        manufacturer=MANUFACTURER,
        institution_name=settings.institution_name or None,
    )
    draft.ContentDate, draft.ContentTime = old.ContentDate, old.ContentTime
    draft.InstanceCreationDate, draft.InstanceCreationTime = old.ContentDate, old.ContentTime
    for contribution in draft.get("ContributingEquipmentSequence", []):
        contribution.ContributionDateTime = f"{old.ContentDate}{old.ContentTime}"
    instance = db.scalar(select(DicomInstance).where(DicomInstance.rejects_id == rejected.id))
    if instance is None:
        instance = DicomInstance(
            scan_id=scan_id,
            kind="rejection",
            sop_class_uid=KEY_OBJECT_SELECTION,
            series_instance_uid=ident.series_instance_uid,
            sop_instance_uid=new_uid(settings.uid_root),
            content_sha256=hashlib.sha256(to_bytes(draft)).hexdigest(),
            rejects_id=rejected.id,
        )
        db.add(instance)
        db.flush()
    return dicom_instances.stamp("rejection", draft, instance)
