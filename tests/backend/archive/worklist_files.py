"""Worklist entries as the hospital's scheduler would leave them for Orthanc's worklist plugin (``.wl`` files)."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import ExplicitVRLittleEndian, generate_uid


def write_entry(
    folder: Path,
    name: str,
    *,
    patient_id: str | None,
    patient_name: str = "Roe^Ann",
    birth_date: str = "20100305",
    sex: str = "F",
    height_m: float | None = 1.58,
    weight_kg: float | None = 47.0,
    accession: str = "ACC-1001",
    study_uid: str | None = None,
    date: dt.date | None = None,
    modality: str = "US",
) -> str:
    """Write ``name``.wl into ``folder``; returns its Study Instance UID."""
    ds = Dataset()
    ds.SpecificCharacterSet = "ISO_IR 192"
    if patient_id is not None:
        ds.PatientID = patient_id
    ds.PatientName = patient_name
    ds.PatientBirthDate = birth_date
    ds.PatientSex = sex
    if height_m is not None:
        ds.PatientSize = f"{height_m:.2f}"
    if weight_kg is not None:
        ds.PatientWeight = f"{weight_kg:.1f}"
    ds.AccessionNumber = accession
    ds.StudyInstanceUID = study_uid or generate_uid(prefix="2.25.")
    ds.RequestedProcedureID = "RP-" + accession[-4:]
    ds.RequestedProcedureDescription = "Ultrasound scoliosis assessment"
    step = Dataset()
    step.Modality = modality
    step.ScheduledStationAETitle = "SONOSPINE"
    step.ScheduledProcedureStepStartDate = (date or dt.datetime.now(dt.UTC).date()).strftime("%Y%m%d")
    step.ScheduledProcedureStepStartTime = "093000"
    step.ScheduledProcedureStepID = "SPS-" + accession[-4:]
    step.ScheduledProcedureStepDescription = "Spine, robotic ultrasound"
    ds.ScheduledProcedureStepSequence = Sequence([step])
    ds.file_meta = FileMetaDataset()
    ds.file_meta.MediaStorageSOPClassUID = "1.2.276.0.7230010.3.1.0.1"  # DCMTK's worklist file class
    ds.file_meta.MediaStorageSOPInstanceUID = generate_uid()
    ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds.preamble = b"\x00" * 128
    ds.save_as(folder / f"{name}.wl", enforce_file_format=True)
    return str(ds.StudyInstanceUID)
