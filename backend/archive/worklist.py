"""The archive's Modality Worklist: the day's scheduled exams, by DIMSE C-FIND (``pynetdicom``).

A query asks for the scheduled procedure steps of this modality (``SONOSPINE_ARCHIVE__MODALITY``, default US) on
one date; each answer becomes a :class:`WorklistEntry`. An entry is used to start a scan: its patient is found
by ID (the MRN) or created from the entry's demographics, and the scan carries the entry's accession number,
requested procedure and study UID into its DICOM exports.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import asdict, dataclass
from typing import Any

from pydicom.dataset import Dataset
from pydicom.sequence import Sequence

from backend.errors import ArchiveNotConfigured, ArchiveRejected, ArchiveUnavailable
from backend.settings import ArchiveSettings

FIND_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class WorklistEntry:
    patient_id: str
    patient_name: str  # DICOM PN, e.g. "Doe^Jane"
    birth_date: str  # YYYYMMDD or ""
    sex: str  # M, F, O or ""
    height_m: float | None
    weight_kg: float | None
    accession_number: str
    study_instance_uid: str
    requested_procedure_id: str
    requested_procedure: str
    scheduled_start: str  # YYYYMMDDHHMM or YYYYMMDD
    scheduled_station_aet: str
    step_id: str

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _query(date: dt.date, modality: str) -> Dataset:
    ds = Dataset()
    for keyword in (
        "PatientName",
        "PatientID",
        "PatientBirthDate",
        "PatientSex",
        "PatientSize",
        "PatientWeight",
        "AccessionNumber",
        "StudyInstanceUID",
        "RequestedProcedureID",
        "RequestedProcedureDescription",
    ):
        setattr(ds, keyword, "")
    step = Dataset()
    step.Modality = modality
    step.ScheduledProcedureStepStartDate = date.strftime("%Y%m%d")
    step.ScheduledProcedureStepStartTime = ""
    step.ScheduledStationAETitle = ""
    step.ScheduledProcedureStepID = ""
    step.ScheduledProcedureStepDescription = ""
    ds.ScheduledProcedureStepSequence = Sequence([step])
    return ds


def _number(value: object) -> float | None:
    try:
        number = float(str(value))
    except (TypeError, ValueError):
        return None
    return number if number > 0 else None


def _entry(ds: Dataset) -> WorklistEntry:
    steps = ds.get("ScheduledProcedureStepSequence") or [Dataset()]
    step = steps[0]
    when = (
        f"{step.get('ScheduledProcedureStepStartDate', '')}{str(step.get('ScheduledProcedureStepStartTime', ''))[:4]}"
    )
    return WorklistEntry(
        patient_id=str(ds.get("PatientID", "") or "").strip(),
        patient_name=str(ds.get("PatientName", "") or ""),
        birth_date=str(ds.get("PatientBirthDate", "") or ""),
        sex=str(ds.get("PatientSex", "") or ""),
        height_m=_number(ds.get("PatientSize")),
        weight_kg=_number(ds.get("PatientWeight")),
        accession_number=str(ds.get("AccessionNumber", "") or ""),
        study_instance_uid=str(ds.get("StudyInstanceUID", "") or ""),
        requested_procedure_id=str(ds.get("RequestedProcedureID", "") or ""),
        requested_procedure=str(ds.get("RequestedProcedureDescription", "") or ""),
        scheduled_start=when,
        scheduled_station_aet=str(step.get("ScheduledStationAETitle", "") or ""),
        step_id=str(step.get("ScheduledProcedureStepID", "") or ""),
    )


def find(settings: ArchiveSettings, date: dt.date) -> list[WorklistEntry]:
    """The worklist entries of ``date`` for this modality, in the archive's order."""
    from pynetdicom import AE
    from pynetdicom.sop_class import ModalityWorklistInformationFind  # type: ignore[attr-defined]

    if settings.worklist_host is None:
        raise ArchiveNotConfigured(
            "no worklist is configured: set SONOSPINE_ARCHIVE__WORKLIST_HOST (and __WORKLIST_PORT, __WORKLIST_AET)"
        )
    ae = AE(ae_title=settings.calling_aet)
    ae.add_requested_context(ModalityWorklistInformationFind)
    ae.acse_timeout = ae.dimse_timeout = ae.network_timeout = FIND_TIMEOUT_S
    where = f"{settings.worklist_aet}@{settings.worklist_host}:{settings.worklist_port}"
    assoc = ae.associate(settings.worklist_host, settings.worklist_port, ae_title=settings.worklist_aet)
    if not assoc.is_established:
        raise ArchiveUnavailable(f"the worklist at {where} did not accept an association (is it running?)")
    entries = []
    try:
        for status, identifier in assoc.send_c_find(_query(date, settings.modality), ModalityWorklistInformationFind):
            if status is None or "Status" not in status:  # no answer, or the archive aborted the association
                raise ArchiveRejected(
                    f"the worklist at {where} refused the query (association aborted; is the AE title "
                    f"{settings.calling_aet!r} allowed to query it?)"
                )
            code = int(status.Status)
            if code in (0xFF00, 0xFF01) and identifier is not None:
                entries.append(_entry(identifier))
            elif code != 0x0000:
                raise ArchiveRejected(f"the worklist at {where} answered the query with status {code:#06x}")
    finally:
        assoc.release()
    return entries
