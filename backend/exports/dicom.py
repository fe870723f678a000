"""A finished scan as DICOM: the coronal image as a Secondary Capture Image with its pixel spacing and angles.

The angles travel in the image's attributes (Image Comments and a Derivation Description a person can read)
and, one per curve, in a Comprehensive SR document built by ``build_sr`` that references the image.
UIDs are derived from the scan (``2.25.`` + a hash), so exporting the same scan twice gives the same UIDs.
"""

from __future__ import annotations

import datetime as dt
import io

import numpy as np
from PIL import Image
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import PYDICOM_IMPLEMENTATION_UID, ExplicitVRLittleEndian, generate_uid
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.tables import Patient, Scan, Sex
from backend.errors import Conflict
from backend.exports.report import ScanReport, parse_report, png_pixel_spacing_mm
from backend.services import scans

SECONDARY_CAPTURE = "1.2.840.10008.5.1.4.1.1.7"
COMPREHENSIVE_SR = "1.2.840.10008.5.1.4.1.1.88.33"
_SEX = {Sex.female: "F", Sex.male: "M", Sex.other: "O", Sex.unknown: ""}
MANUFACTURER = "SonoSpine"


def _uid(scan: Scan, what: str) -> str:
    return generate_uid(entropy_srcs=["sonospine", what, str(scan.id), scan.created_at.isoformat()])


def angle_summary(report: ScanReport) -> str:
    """One line per curve, top to bottom, e.g. ``T5–T12 convex right: SPA 27.9°, Cobb estimate 30.4°``."""
    lines = [
        f"{c.level_text} convex {c.convex}: SPA {c.spa_deg:.1f} deg, Cobb estimate {c.cobb_estimate_deg:.1f} deg"
        for c in report.curves
    ]
    if report.max_cobb_estimate_deg is not None:
        lines.append(f"max Cobb estimate {report.max_cobb_estimate_deg:.1f} deg")
    return "; ".join(lines) or "no curve found"


def _common(ds: Dataset, patient: Patient, scan: Scan, modality: str) -> None:
    when = scan.ended_at or scan.created_at
    ds.SpecificCharacterSet = "ISO_IR 192"  # UTF-8 names
    ds.PatientName = f"{patient.family_name}^{patient.given_name}"
    ds.PatientID = patient.mrn
    ds.PatientBirthDate = patient.birth_date.strftime("%Y%m%d")
    ds.PatientSex = _SEX[patient.sex]
    ds.PatientSize = f"{patient.height_cm / 100:.3f}"  # [m]
    ds.PatientWeight = f"{patient.weight_kg:.1f}"  # [kg]
    ds.StudyInstanceUID = _uid(scan, "study")
    ds.StudyDate = when.strftime("%Y%m%d")
    ds.StudyTime = when.strftime("%H%M%S")
    ds.StudyID = str(scan.id)[:16]
    ds.AccessionNumber = ""
    ds.ReferringPhysicianName = ""
    ds.StudyDescription = "Robotic ultrasound scoliosis assessment"
    ds.Modality = modality
    ds.Manufacturer = MANUFACTURER
    ds.InstanceNumber = 1
    ds.ContentDate = ds.StudyDate
    ds.ContentTime = ds.StudyTime


def _file_meta(sop_class: str, sop_instance: str) -> FileMetaDataset:
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class
    meta.MediaStorageSOPInstanceUID = sop_instance
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    meta.ImplementationClassUID = PYDICOM_IMPLEMENTATION_UID
    return meta


def _pixels(png: bytes) -> tuple[np.ndarray, str]:
    with Image.open(io.BytesIO(png)) as image:
        if image.mode in ("L", "LA", "1", "I", "I;16"):
            return np.asarray(image.convert("L"), dtype=np.uint8), "MONOCHROME2"
        return np.asarray(image.convert("RGB"), dtype=np.uint8), "RGB"


def build_secondary_capture(
    patient: Patient, scan: Scan, report: ScanReport, png: bytes, spacing_mm: tuple[float, float]
) -> Dataset:
    """The coronal image (8-bit) with Pixel Spacing (row, column) [mm] and the angles in its attributes."""
    pixels, photometric = _pixels(png)
    ds = Dataset()
    ds.file_meta = _file_meta(SECONDARY_CAPTURE, _uid(scan, "coronal-image"))
    _common(ds, patient, scan, modality="US")
    ds.SOPClassUID = SECONDARY_CAPTURE
    ds.SOPInstanceUID = ds.file_meta.MediaStorageSOPInstanceUID
    ds.SeriesInstanceUID = _uid(scan, "series-image")
    ds.SeriesNumber = 1
    ds.SeriesDescription = "Coronal projection of the spine"
    ds.ConversionType = "WSD"  # workstation: derived from the compounded ultrasound volume
    ds.PatientOrientation = ""
    ds.BodyPartExamined = "SPINE"  # unpaired: this tells validators why Laterality (type 2C) is absent
    ds.ImageType = ["DERIVED", "SECONDARY"]
    ds.DerivationDescription = f"Volume projection of tracked ultrasound frames. {angle_summary(report)}"[:1024]
    ds.ImageComments = angle_summary(report)[:10240]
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


def _code(value: str, scheme: str, meaning: str) -> Dataset:
    item = Dataset()
    item.CodeValue, item.CodingSchemeDesignator, item.CodeMeaning = value, scheme, meaning
    return item


# Local codes ("99" = private coding scheme, PS3.16 §8.2): no standard code names an SPA or an ultrasound Cobb
# estimate; DCM 121071 "Finding" and UCUM "deg" are standard.
LOCAL_SCHEME = "99SONOSPINE"


def _num(name: Dataset, value_deg: float) -> Dataset:
    item = Dataset()
    item.RelationshipType = "CONTAINS"
    item.ValueType = "NUM"
    item.ConceptNameCodeSequence = Sequence([name])
    measured = Dataset()
    measured.NumericValue = f"{value_deg:.2f}"
    measured.MeasurementUnitsCodeSequence = Sequence([_code("deg", "UCUM", "degree")])
    item.MeasuredValueSequence = Sequence([measured])
    return item


def _text(name: Dataset, text: str) -> Dataset:
    item = Dataset()
    item.RelationshipType = "CONTAINS"
    item.ValueType = "TEXT"
    item.ConceptNameCodeSequence = Sequence([name])
    item.TextValue = text[:1024]
    return item


def build_sr(patient: Patient, scan: Scan, report: ScanReport, image: Dataset) -> Dataset:
    """A Comprehensive SR: per curve its levels, convexity, SPA and Cobb estimate; references the SC image."""
    ds = Dataset()
    ds.file_meta = _file_meta(COMPREHENSIVE_SR, _uid(scan, "sr"))
    _common(ds, patient, scan, modality="SR")
    ds.SOPClassUID = COMPREHENSIVE_SR
    ds.SOPInstanceUID = ds.file_meta.MediaStorageSOPInstanceUID
    ds.SeriesInstanceUID = _uid(scan, "series-sr")
    ds.SeriesNumber = 2
    ds.ValueType = "CONTAINER"
    ds.ContinuityOfContent = "SEPARATE"
    ds.ConceptNameCodeSequence = Sequence([_code("SCOLIOSIS-US", LOCAL_SCHEME, "Ultrasound scoliosis assessment")])
    ds.CompletionFlag = "COMPLETE"
    ds.VerificationFlag = "UNVERIFIED"
    ds.PreliminaryFlag = "FINAL"
    ds.InstanceCreationDate = dt.datetime.now(dt.UTC).strftime("%Y%m%d")
    evidence = Dataset()
    evidence.StudyInstanceUID = image.StudyInstanceUID
    series = Dataset()
    series.SeriesInstanceUID = image.SeriesInstanceUID
    ref = Dataset()
    ref.ReferencedSOPClassUID, ref.ReferencedSOPInstanceUID = image.SOPClassUID, image.SOPInstanceUID
    series.ReferencedSOPSequence = Sequence([ref])
    evidence.ReferencedSeriesSequence = Sequence([series])
    ds.CurrentRequestedProcedureEvidenceSequence = Sequence([evidence])
    ds.PerformedProcedureCodeSequence = Sequence()
    ds.ReferencedPerformedProcedureStepSequence = Sequence()
    scheme = Dataset()
    scheme.CodingSchemeDesignator = LOCAL_SCHEME
    scheme.CodingSchemeName = "SonoSpine measurements"
    scheme.CodingSchemeResponsibleOrganization = MANUFACTURER
    ds.CodingSchemeIdentificationSequence = Sequence([scheme])
    content = []
    for index, curve in enumerate(report.curves, start=1):
        content.append(
            _text(_code("121071", "DCM", "Finding"), f"curve {index}: {curve.level_text}, convex {curve.convex}")
        )
        content.append(
            _num(_code(f"SPA-{index}", LOCAL_SCHEME, f"Spinous process angle, curve {index}"), curve.spa_deg)
        )
        content.append(
            _num(_code(f"COBB-{index}", LOCAL_SCHEME, f"Cobb angle estimate, curve {index}"), curve.cobb_estimate_deg)
        )
    if report.max_cobb_estimate_deg is not None:
        content.append(
            _num(_code("COBB-MAX", LOCAL_SCHEME, "Largest Cobb angle estimate"), report.max_cobb_estimate_deg)
        )
    ds.ContentSequence = Sequence(content)
    return ds


def to_bytes(ds: Dataset) -> bytes:
    buffer = io.BytesIO()
    ds.save_as(buffer, enforce_file_format=True)
    return buffer.getvalue()


def _inputs(
    db: Session, store: ArtifactStore, scan_id: int
) -> tuple[Patient, Scan, ScanReport, bytes, tuple[float, float]]:
    scan = scans.load(db, scan_id, with_details=True)
    report = parse_report(scan_id, scan.report)
    row = scans.artifact(db, scan_id, "coronal.png")
    png = store.read(row.relpath)
    spacing = report.pixel_spacing_mm() or png_pixel_spacing_mm(png)
    if spacing is None:
        raise Conflict(
            f"scan {scan_id}: the coronal image's pixel spacing is unknown (neither report.coronal.pixel_spacing_mm "
            "nor the PNG's pHYs chunk gives it); DICOM export needs it"
        )
    patient = db.get(Patient, scan.patient_id)
    assert patient is not None  # foreign key
    return patient, scan, report, png, spacing


def export_scan(db: Session, store: ArtifactStore, scan_id: int) -> bytes:
    patient, scan, report, png, spacing = _inputs(db, store, scan_id)
    return to_bytes(build_secondary_capture(patient, scan, report, png, spacing))


def export_sr(db: Session, store: ArtifactStore, scan_id: int) -> bytes:
    patient, scan, report, png, spacing = _inputs(db, store, scan_id)
    image = build_secondary_capture(patient, scan, report, png, spacing)
    return to_bytes(build_sr(patient, scan, report, image))
