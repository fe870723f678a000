"""A finished scan as DICOM: the modules every object shares, and the coronal image as a Secondary Capture Image.

The objects of a scan (:mod:`backend.exports.dicom_instances` assembles them and gives them their UIDs):

- the coronal image, Secondary Capture Image Storage, with its pixel spacing and the angles in its attributes;
- the sweep, Enhanced US Volume Storage, every tracked frame with its position and orientation
  (:mod:`backend.exports.dicom_sweep`);
- the measurements, a Comprehensive SR following TID 1500, SNOMED CT 285285000 "Cobb angle" in degrees, one
  measurement group per curve with its levels (:mod:`backend.exports.dicom_sr`).

Patient, study and equipment come from the scan record: the accession number and study UID of the worklist entry
it was started from (else a study UID made at the first export and kept), the institution from the settings
(``SONOSPINE_DICOM__INSTITUTION_NAME``), and the study date and time of the scan's start (UTC, with its
Timezone Offset From UTC), not of the export.
"""

from __future__ import annotations

import datetime as dt
import io
from dataclasses import dataclass

import numpy as np
from PIL import Image
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import PYDICOM_IMPLEMENTATION_UID, UID, ExplicitVRLittleEndian

from backend.db.tables import Patient, Scan, Sex
from backend.exports.report import ScanReport, completeness_statement
from backend.settings import DicomSettings

SECONDARY_CAPTURE = "1.2.840.10008.5.1.4.1.1.7"
COMPREHENSIVE_SR = "1.2.840.10008.5.1.4.1.1.88.33"
ENHANCED_US_VOLUME = "1.2.840.10008.5.1.4.1.1.6.2"
KEY_OBJECT_SELECTION = "1.2.840.10008.5.1.4.1.1.88.59"
_SEX = {Sex.female: "F", Sex.male: "M", Sex.other: "O", Sex.unknown: ""}
MANUFACTURER = "SonoSpine"
MODEL_NAME = "SonoSpine robotic ultrasound"
SOFTWARE_VERSION = "0.1.0"


@dataclass(frozen=True)
class StudyContext:
    """What every object of one scan shares."""

    patient: Patient
    scan: Scan
    report: ScanReport
    study_instance_uid: str
    settings: DicomSettings

    @property
    def study_time(self) -> dt.datetime:
        return (self.scan.started_at or self.scan.created_at).astimezone(dt.UTC)

    @property
    def content_time(self) -> dt.datetime:
        return (self.scan.ended_at or self.scan.started_at or self.scan.created_at).astimezone(dt.UTC)


@dataclass(frozen=True)
class InstanceIdentity:
    series_instance_uid: str
    series_number: int
    sop_instance_uid: str


def _deg(value: float | None) -> str:
    return "not measured" if value is None else f"{value:.1f} deg"


def angle_summary(report: ScanReport) -> str:
    """One line per curve, top to bottom, e.g. ``T5–T12 convex right: SPA 27.9°, Cobb estimate 30.4°``."""
    lines = []
    for c in report.curves:
        line = f"{c.level_text} convex {c.convex}: SPA {_deg(c.spa_deg)}, Cobb estimate {_deg(c.cobb_estimate_deg)}"
        if c.cobb_equivalent is not None:
            low, high = c.cobb_equivalent.ci95_deg
            eq = c.cobb_equivalent
            line += f", Cobb-equivalent {eq.deg:.1f} deg (95 % {low:.1f}-{high:.1f}, {eq.category})"
        lines.append(line)
    if report.max_cobb_estimate_deg is not None:
        lines.append(f"max Cobb estimate {report.max_cobb_estimate_deg:.1f} deg")
    summary = "; ".join(lines) or "no curve found"
    if report.is_partial and report.completeness is not None:
        return (
            f"{completeness_statement(report.completeness)} {summary}"  # a stopped sweep's angles never read as whole
        )
    return summary


def da(when: dt.datetime) -> str:
    return when.astimezone(dt.UTC).strftime("%Y%m%d")


def tm(when: dt.datetime) -> str:
    return when.astimezone(dt.UTC).strftime("%H%M%S")


def patient_study_modules(ds: Dataset, ctx: StudyContext, modality: str) -> None:
    """Patient, General Study, Patient Study, General Equipment and the SOP Common character set and time zone."""
    patient, scan = ctx.patient, ctx.scan
    ds.SpecificCharacterSet = "ISO_IR 192"  # UTF-8 names
    ds.TimezoneOffsetFromUTC = "+0000"  # every date and time below is UTC
    ds.PatientName = f"{patient.family_name}^{patient.given_name}"
    ds.PatientID = patient.mrn
    ds.PatientBirthDate = patient.birth_date.strftime("%Y%m%d")
    ds.PatientSex = _SEX[patient.sex]
    ds.PatientSize = f"{patient.height_cm / 100:.3f}"  # [m]
    ds.PatientWeight = f"{patient.weight_kg:.1f}"  # [kg]
    ds.StudyInstanceUID = ctx.study_instance_uid
    ds.StudyDate, ds.StudyTime = da(ctx.study_time), tm(ctx.study_time)
    ds.StudyID = str(scan.id)[:16]
    ds.AccessionNumber = scan.accession_number or ""
    ds.ReferringPhysicianName = ""
    ds.StudyDescription = "Robotic ultrasound scoliosis assessment"
    ds.Modality = modality
    ds.SeriesDate, ds.SeriesTime = ds.StudyDate, ds.StudyTime
    ds.Manufacturer = MANUFACTURER
    ds.ManufacturerModelName = MODEL_NAME
    ds.SoftwareVersions = SOFTWARE_VERSION
    ds.InstitutionName = ctx.settings.institution_name
    if ctx.settings.institution_department:
        ds.InstitutionalDepartmentName = ctx.settings.institution_department
    ds.StationName = ctx.settings.station_name
    ds.InstanceNumber = 1
    ds.ContentDate, ds.ContentTime = da(ctx.content_time), tm(ctx.content_time)


def identify(ds: Dataset, sop_class: str, ident: InstanceIdentity) -> None:
    ds.preamble = b"\x00" * 128  # a Part 10 file however it is written (dicomweb-client writes it as it is)
    ds.file_meta = file_meta(sop_class, ident.sop_instance_uid)
    ds.SOPClassUID = sop_class
    ds.SOPInstanceUID = ident.sop_instance_uid
    ds.SeriesInstanceUID = ident.series_instance_uid
    ds.SeriesNumber = ident.series_number


def file_meta(sop_class: str, sop_instance: str) -> FileMetaDataset:
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = UID(sop_class)
    meta.MediaStorageSOPInstanceUID = UID(sop_instance)
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    meta.ImplementationClassUID = PYDICOM_IMPLEMENTATION_UID
    return meta


def _pixels(png: bytes) -> tuple[np.ndarray, str]:
    with Image.open(io.BytesIO(png)) as image:
        if image.mode in ("L", "LA", "1", "I", "I;16"):
            return np.asarray(image.convert("L"), dtype=np.uint8), "MONOCHROME2"
        return np.asarray(image.convert("RGB"), dtype=np.uint8), "RGB"


def build_secondary_capture(
    ctx: StudyContext, ident: InstanceIdentity, png: bytes, spacing_mm: tuple[float, float]
) -> Dataset:
    """The coronal image (8-bit) with Pixel Spacing (row, column) [mm] and the angles in its attributes."""
    pixels, photometric = _pixels(png)
    ds = Dataset()
    patient_study_modules(ds, ctx, modality="US")
    identify(ds, SECONDARY_CAPTURE, ident)
    ds.SeriesDescription = "Coronal projection of the spine"
    ds.ConversionType = "WSD"  # workstation: derived from the compounded ultrasound volume
    ds.PatientOrientation = ""
    ds.BodyPartExamined = "SPINE"  # unpaired: this tells validators why Laterality (type 2C) is absent
    ds.ImageType = ["DERIVED", "SECONDARY"]
    ds.DerivationDescription = f"Volume projection of tracked ultrasound frames. {angle_summary(ctx.report)}"[:1024]
    ds.ImageComments = angle_summary(ctx.report)[:10240]
    ds.BurnedInAnnotation = "YES"  # orientation marks and scale bar are drawn in
    ds.PixelSpacing = [f"{spacing_mm[0]:.6g}", f"{spacing_mm[1]:.6g}"]
    ds.PixelSpacingCalibrationType = "GEOMETRY"
    ds.PixelSpacingCalibrationDescription = "from the tracked probe poses of the reconstruction"
    ds.Rows, ds.Columns = int(pixels.shape[0]), int(pixels.shape[1])
    ds.SamplesPerPixel = 1 if photometric == "MONOCHROME2" else 3
    ds.PhotometricInterpretation = photometric
    if photometric == "RGB":
        ds.PlanarConfiguration = 0
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 8, 8, 7, 0
    ds.LossyImageCompression = "00"
    ds.PixelData = pixels.tobytes()
    return ds


def to_bytes(ds: Dataset) -> bytes:
    buffer = io.BytesIO()
    ds.save_as(buffer, enforce_file_format=True)
    return buffer.getvalue()
