"""The tracked sweep as an Ultrasound Multi-frame Image, with every frame's position and orientation.

Every ``sweep_frame_step``-th frame of the scan's ``frames/`` directory (``sonospine.frames/1``), averaged over
``sweep_pixel_block`` × ``sweep_pixel_block`` pixels (the detector's 160 × 120 view, 0.5 mm, by default), in
acquisition order, with its time in the Frame Time Vector and its pixel size in the US Region Calibration.

**Frame positions.** The standard's Enhanced US Volume requires its frames to be parallel (one shared Plane
Orientation (Volume)); the frames of a sweep that keeps the probe normal to the back tilt with its sagittal
profile by ±15° or more, so a shared orientation would misplace their deep pixels by centimetres. The exact pose
of each frame therefore travels in a private block of this object (a Standard Extended SOP Class, PS3.4 §B.1.3),
in the Frame of Reference it names (the patient frame P of the reconstruction, mm: x to the patient's right,
y cranial, z posterior; origin at the L5 spinous-process tip):

- ``(0071,0010)`` private creator ``SONOSPINE 1.0``;
- ``(0071,1001)`` FD, 3 values per frame: position of the centre of the frame's first pixel [mm];
- ``(0071,1002)`` FD, 6 values per frame: direction cosines of its rows (the probe's x, along the aperture) and of
  its columns (the probe's z, into the patient), as Image Orientation (Patient) would give them;
- ``(0071,1003)`` LO: a line that says so.

The robot holds the probe: the poses come from the arm's kinematics and the probe calibration.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
from pydicom.dataset import Dataset
from pydicom.sequence import Sequence
from pydicom.tag import Tag
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.exports import dicom_instances
from backend.exports.dicom import (
    InstanceIdentity,
    StudyContext,
    identify,
    patient_study_modules,
)
from backend.exports.dicom_uids import derived_uid
from backend.settings import DicomSettings
from models.reconstruction.store import FramesReader
from models.ultrasound.geometry import ProbeGeometry

FRAMES_DIR = "frames"


def _dt(when: dt.datetime) -> str:
    return when.astimezone(dt.UTC).strftime("%Y%m%d%H%M%S.%f")


def _blocks(images: np.ndarray, block: int) -> np.ndarray:
    n, h, w = images.shape
    h2, w2 = h // block, w // block
    cropped = images[:, : h2 * block, : w2 * block].astype(np.float32)
    return np.rint(cropped.reshape(n, h2, block, w2, block).mean(axis=(2, 4))).astype(np.uint8)


def scaled(geometry: ProbeGeometry, block: int) -> ProbeGeometry:
    """The geometry of frames averaged over ``block`` × ``block`` pixels (same field of view)."""
    return ProbeGeometry(
        width_px=geometry.width_px // block,
        height_px=geometry.height_px // block,
        pixel_mm=geometry.pixel_mm * block,
        elevation_mm=geometry.elevation_mm,
    )


PRIVATE_CREATOR = "SONOSPINE 1.0"
PRIVATE_GROUP = 0x0071
US_MULTIFRAME = "1.2.840.10008.5.1.4.1.1.3.1"


def _region(rows: int, cols: int, pitch_mm: float) -> Dataset:
    """One US region over the whole frame, its pixels ``pitch_mm`` square (PS3.3 C.8.5.5)."""
    region = Dataset()
    region.RegionSpatialFormat = 1  # 2D
    region.RegionDataType = 1  # tissue
    region.RegionFlags = 0
    region.RegionLocationMinX0, region.RegionLocationMinY0 = 0, 0
    region.RegionLocationMaxX1, region.RegionLocationMaxY1 = cols - 1, rows - 1
    region.PhysicalUnitsXDirection, region.PhysicalUnitsYDirection = 3, 3  # cm
    region.PhysicalDeltaX = region.PhysicalDeltaY = pitch_mm / 10.0
    region.ReferencePixelX0, region.ReferencePixelY0 = cols // 2, 0
    region.ReferencePixelPhysicalValueX, region.ReferencePixelPhysicalValueY = 0.0, 0.0
    return region


def build_sweep(
    ctx: StudyContext,
    ident: InstanceIdentity,
    images: np.ndarray,
    T_patient_probe: np.ndarray,
    time_s: np.ndarray,
    geometry: ProbeGeometry,
) -> Dataset:
    """``images`` (n, H, W) uint8 with ``geometry``'s pixels, poses (n, 4, 4) [m] in P, times (n,) [s]."""
    pixels = np.ascontiguousarray(images, dtype=np.uint8)
    n, rows, cols = pixels.shape
    ds = Dataset()
    patient_study_modules(ds, ctx, modality="US")
    identify(ds, US_MULTIFRAME, ident)
    ds.SeriesDescription = "Tracked ultrasound sweep"
    ds.BodyPartExamined = "SPINE"
    ds.PatientOrientation = ""
    ds.FrameOfReferenceUID = derived_uid(ctx.settings.uid_root, f"{ctx.study_instance_uid}/frame-of-reference")
    ds.PositionReferenceIndicator = "L5 spinous process"
    ds.ImageType = ["ORIGINAL", "PRIMARY"]
    ds.AcquisitionDateTime = _dt(ctx.study_time + dt.timedelta(seconds=float(time_s[0])))
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.Rows, ds.Columns = rows, cols
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 8, 8, 7, 0
    ds.LossyImageCompression = "00"
    ds.NumberOfFrames = n
    ds.FrameIncrementPointer = Tag("FrameTimeVector")
    ds.FrameTimeVector = [0.0] + [float(v) for v in np.diff(time_s) * 1000.0]  # [ms] between frames
    ds.SequenceOfUltrasoundRegions = Sequence([_region(rows, cols, geometry.pixel_mm)])
    ds.TransducerData = "linear array, robot-held"
    ds.ProcessingFunction = "B-MODE"
    first_pixel_probe_mm = np.array([float(geometry.lateral_mm(0.0)), 0.0, float(geometry.depth_of_row_mm(0.0))])
    positions: list[float] = []
    orientations: list[float] = []
    for T in T_patient_probe:
        R, p_mm = T[:3, :3], T[:3, 3] * 1000.0
        positions.extend(float(v) for v in R @ first_pixel_probe_mm + p_mm)
        orientations.extend(float(v) for v in np.concatenate([R[:, 0], R[:, 2]]))
    block = ds.private_block(PRIVATE_GROUP, PRIVATE_CREATOR, create=True)
    block.add_new(0x01, "FD", positions)
    block.add_new(0x02, "FD", orientations)
    block.add_new(0x03, "LO", "per frame: first pixel mm (3), row/column cosines (6)")
    ds.PixelData = pixels.tobytes()
    return ds


def frame_poses(ds: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(positions (n, 3) [mm], orientations (n, 6)) read back from an object made by :func:`build_sweep`."""
    block = ds.private_block(PRIVATE_GROUP, PRIVATE_CREATOR)
    return (
        np.asarray(block[0x01].value, dtype=float).reshape(-1, 3),
        np.asarray(block[0x02].value, dtype=float).reshape(-1, 6),
    )


def sweep_object(
    db: Session, store: ArtifactStore, scan_id: int, settings: DicomSettings
) -> dicom_instances.ExportedObject | None:
    """The scan's sweep, if its frames were recorded (``None`` otherwise: a board experiment, an import)."""
    frames_dir = store.scan_dir(scan_id) / FRAMES_DIR
    if not (frames_dir / "frames.json").is_file():
        return None
    reader = FramesReader(frames_dir)
    step, block, seen = settings.sweep_frame_step, settings.sweep_pixel_block, 0
    images, poses, times = [], [], []
    for batch in reader.chunks():  # one chunk at a time: a whole scan's frames are ~0.5 GB
        keep = (seen + np.arange(len(batch))) % step == 0
        seen += len(batch)
        images.append(_blocks(batch.images[keep], block))
        poses.append(batch.T_patient_probe[keep])
        times.append(batch.time_s[keep])
    if seen == 0:
        return None
    ctx, _ = dicom_instances.context(db, store, scan_id, settings)
    ident = dicom_instances.series_identity(db, scan_id, "sweep", settings)
    ds = build_sweep(
        ctx,
        ident,
        np.concatenate(images),
        np.concatenate(poses),
        np.concatenate(times),
        scaled(reader.header.geometry, block),
    )
    return dicom_instances.stamp("sweep", ds, dicom_instances.identity(db, scan_id, "sweep", ds, settings))
