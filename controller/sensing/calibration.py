"""Calibrations of a robot's sensors: stored, versioned records with the procedure that made them.

- ``ProbeCalibration`` (per robot and probe): the **spatial** map from a source image's pixels to the probe frame
  (pixel spacing, the pixel of the face centre, the lateral direction) and the **temporal** lag of its timestamps
  (an image stamped ``t`` was taken at ``t - lag_s``). ``to_detector`` resamples a source image through it onto
  the detector's input grid (640 × 480 at 0.125 mm, column 319.5 on the probe axis, row 0 at the face).
- ``CameraCalibration`` (per robot and depth camera): the extrinsic ``T_robot_camera``.

Both are JSON documents ``sonospine.calibration/1`` (``kind`` ``probe`` | ``camera``), kept in the robot's record;
a record that names another robot, or values outside what is physically possible, is refused before anything moves.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from controller.errors import CalibrationError
from controller.types import FloatArray

CALIBRATION_SCHEMA = "sonospine.calibration/1"
MAX_LAG_S = 0.5  # a lag above this is a broken clock or a wrong stream, not a latency
SPACING_RANGE_MM = (0.01, 2.0)

# The detector's input grid (models.ultrasound.ProbeGeometry's defaults; the detector is trained on it).
DETECTOR_WIDTH_PX, DETECTOR_HEIGHT_PX, DETECTOR_PIXEL_MM = 640, 480, 0.125


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


@dataclass(frozen=True)
class ProbeCalibration:
    """Image pixel ↔ probe frame, and the image lag. Pixel coordinates are continuous, integers at pixel centres.

    ``x_probe_mm = lateral_sign · (col − origin_col) · spacing_lateral_mm``,
    ``z_probe_mm = (row − origin_row) · spacing_axial_mm``."""

    robot: str
    probe: str
    width_px: int = DETECTOR_WIDTH_PX
    height_px: int = DETECTOR_HEIGHT_PX
    spacing_lateral_mm: float = DETECTOR_PIXEL_MM
    spacing_axial_mm: float = DETECTOR_PIXEL_MM
    origin_col: float = (DETECTOR_WIDTH_PX - 1) / 2.0
    origin_row: float = -0.5  # the face is the top edge of row 0
    lateral_sign: Literal[1, -1] = 1
    lag_s: float = 0.0
    version: int = 1
    method: str = "nominal (the probe's data sheet)"
    created_at: str = field(default_factory=_now)

    def __post_init__(self) -> None:
        for name in ("spacing_lateral_mm", "spacing_axial_mm"):
            value = getattr(self, name)
            lo, hi = SPACING_RANGE_MM
            if not (math.isfinite(value) and lo <= value <= hi):
                raise CalibrationError(f"probe calibration {name}={value} mm is outside {lo}–{hi} mm per pixel")
        if not (math.isfinite(self.lag_s) and 0.0 <= self.lag_s <= MAX_LAG_S):
            raise CalibrationError(
                f"probe calibration lag_s={self.lag_s} s is outside 0–{MAX_LAG_S} s; a larger lag means a wrong "
                "clock or stream: check the scanner's time source and calibrate again"
            )
        if not (16 <= self.width_px <= 4096 and 16 <= self.height_px <= 4096):
            raise CalibrationError(f"probe calibration image size {self.width_px}×{self.height_px} px is not allowed")
        if self.lateral_sign not in (1, -1):
            raise CalibrationError(f"probe calibration lateral_sign={self.lateral_sign}; allowed: 1, -1")
        if not (math.isfinite(self.origin_col) and math.isfinite(self.origin_row)):
            raise CalibrationError("probe calibration origin_col/origin_row must be finite")
        if self.version < 1:
            raise CalibrationError(f"probe calibration version={self.version} must be >= 1")

    @property
    def is_detector_grid(self) -> bool:
        """Whether source images are already on the detector's grid (no resampling needed)."""
        nominal = ProbeCalibration(self.robot, self.probe)
        keys = ("width_px", "height_px", "spacing_lateral_mm", "spacing_axial_mm", "origin_col", "origin_row")
        return self.lateral_sign == 1 and all(getattr(self, k) == getattr(nominal, k) for k in keys)

    def pixel_to_probe_mm(self, col: FloatArray | float, row: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Probe x and z [mm] of source pixel coordinates."""
        x = self.lateral_sign * (np.asarray(col, dtype=float) - self.origin_col) * self.spacing_lateral_mm
        z = (np.asarray(row, dtype=float) - self.origin_row) * self.spacing_axial_mm
        return x, z

    def probe_mm_to_pixel(self, x_mm: FloatArray | float, z_mm: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        col = self.origin_col + self.lateral_sign * np.asarray(x_mm, dtype=float) / self.spacing_lateral_mm
        row = self.origin_row + np.asarray(z_mm, dtype=float) / self.spacing_axial_mm
        return col, row

    def T_probe_image_mm(self) -> FloatArray:
        """(4, 4): source pixel (col, row, slice, 1) -> probe frame [mm]; the image plane is the probe's x–z plane,
        the slice axis its −y·lateral_sign (so the map is right-handed), 1 mm a slice. This is the "ImageToProbe"
        transform of PLUS and SlicerIGT."""
        s = float(self.lateral_sign)
        T = np.zeros((4, 4))
        T[0, 0], T[0, 3] = s * self.spacing_lateral_mm, -s * self.origin_col * self.spacing_lateral_mm
        T[2, 1], T[2, 3] = self.spacing_axial_mm, -self.origin_row * self.spacing_axial_mm
        T[1, 2] = -s
        T[3, 3] = 1.0
        return T

    def resampler(self) -> DetectorResampler:
        return DetectorResampler(self)

    def with_values(self, **changes: Any) -> ProbeCalibration:
        """A new version with ``changes`` (a new calibration never overwrites the old record)."""
        return replace(self, version=self.version + 1, created_at=_now(), **changes)

    def to_json(self) -> dict[str, Any]:
        return {"schema": CALIBRATION_SCHEMA, "kind": "probe", **asdict(self)}


class DetectorResampler:
    """Resamples source images onto the detector's grid through a spatial calibration (bilinear, separable: the
    map from detector pixels to source pixels is a scale and a shift per axis). Outside the source image: 0."""

    def __init__(self, calibration: ProbeCalibration) -> None:
        self.calibration = calibration
        self.identity = calibration.is_detector_grid
        cols = (np.arange(DETECTOR_WIDTH_PX, dtype=np.float64) - (DETECTOR_WIDTH_PX - 1) / 2.0) * DETECTOR_PIXEL_MM
        rows = (np.arange(DETECTOR_HEIGHT_PX, dtype=np.float64) + 0.5) * DETECTOR_PIXEL_MM
        src_col, src_row = calibration.probe_mm_to_pixel(cols, rows)
        self._cols = _linear_taps(src_col, calibration.width_px)
        self._rows = _linear_taps(src_row, calibration.height_px)

    def __call__(self, pixels: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
        c = self.calibration
        if pixels.shape != (c.height_px, c.width_px):
            raise CalibrationError(
                f"image of {pixels.shape[1]}×{pixels.shape[0]} px does not match the probe calibration's "
                f"{c.width_px}×{c.height_px} px; calibrate this probe at this image size"
            )
        image = _to_uint8(pixels)
        if self.identity:
            return image
        (r0, r1, rw), (c0, c1, cw) = self._rows, self._cols
        src = np.zeros((c.height_px + 1, c.width_px + 1), dtype=np.float32)
        src[:-1, :-1] = image
        by_rows = src[r0] * (1.0 - rw)[:, None] + src[r1] * rw[:, None]
        out = by_rows[:, c0] * (1.0 - cw)[None, :] + by_rows[:, c1] * cw[None, :]
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _linear_taps(coordinate: FloatArray, size: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
    """Indices and weight of linear interpolation at ``coordinate``; taps outside [0, size) point at index ``size``,
    the zero row/column the caller pads the image with, so samples beyond the image read 0."""
    lo = np.floor(coordinate)
    i0 = lo.astype(np.intp)
    i1 = i0 + 1
    i0 = np.where((i0 >= 0) & (i0 < size), i0, size)
    i1 = np.where((i1 >= 0) & (i1 < size), i1, size)
    return i0, i1, (coordinate - lo).astype(np.float32)


def _to_uint8(pixels: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
    if pixels.dtype == np.uint8:
        return pixels
    if pixels.dtype == np.uint16:  # 16-bit scanners: the top 8 of the bits in use
        top = int(pixels.max()) if pixels.size else 0
        shift = max(0, top.bit_length() - 8)
        return (pixels >> shift).astype(np.uint8)
    raise CalibrationError(f"image type {pixels.dtype} is not supported; allowed: uint8, uint16")


@dataclass(frozen=True)
class CameraCalibration:
    """Where the depth camera is in the robot frame: ``T_robot_camera`` (4, 4) [m], camera frame as the camera's
    driver defines it (x right, y down, z forward along the optical axis)."""

    robot: str
    camera: str
    T_robot_camera: tuple[tuple[float, ...], ...]
    residual_mm: float = math.nan  # RMS of the calibration's point fit
    version: int = 1
    method: str = "nominal (the mount's drawing)"
    created_at: str = field(default_factory=_now)

    def __post_init__(self) -> None:
        T = np.asarray(self.T_robot_camera, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CalibrationError("camera calibration T_robot_camera must be a finite 4×4 transform")
        R = T[:3, :3]
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
            raise CalibrationError("camera calibration T_robot_camera's rotation is not a rotation")
        if not np.allclose(T[3], [0, 0, 0, 1]) or np.linalg.norm(T[:3, 3]) > 5.0:
            raise CalibrationError("camera calibration T_robot_camera must be homogeneous, within 5 m of the robot")

    @property
    def matrix(self) -> FloatArray:
        return np.asarray(self.T_robot_camera, dtype=float)

    def with_transform(self, T_robot_camera: FloatArray, **changes: Any) -> CameraCalibration:
        return replace(
            self,
            T_robot_camera=_rows(T_robot_camera),
            version=self.version + 1,
            created_at=_now(),
            **changes,
        )

    def to_json(self) -> dict[str, Any]:
        return {"schema": CALIBRATION_SCHEMA, "kind": "camera", **asdict(self)}


def _rows(T: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(T, dtype=float))


def camera_calibration(robot: str, camera: str, T_robot_camera: FloatArray, **fields: Any) -> CameraCalibration:
    return CameraCalibration(robot, camera, _rows(T_robot_camera), **fields)


def parse_calibration(document: dict[str, Any], *, robot: str) -> ProbeCalibration | CameraCalibration:
    """A stored calibration, checked to belong to ``robot``; errors name what is wrong."""
    if document.get("schema") != CALIBRATION_SCHEMA:
        raise CalibrationError(f"calibration schema {document.get('schema')!r}; expected {CALIBRATION_SCHEMA!r}")
    kind = document.get("kind")
    fields = {k: v for k, v in document.items() if k not in ("schema", "kind")}
    if fields.get("robot") != robot:
        raise CalibrationError(
            f"this {kind} calibration belongs to robot {fields.get('robot')!r}, not {robot!r}; "
            "calibrate this robot (calibrations do not carry over between arms)"
        )
    try:
        if kind == "probe":
            return ProbeCalibration(**fields)
        if kind == "camera":
            fields["T_robot_camera"] = _rows(np.asarray(fields["T_robot_camera"], dtype=float))
            return CameraCalibration(**fields)
    except (TypeError, ValueError, KeyError) as error:
        raise CalibrationError(f"{kind} calibration: {error}") from error
    raise CalibrationError(f"calibration kind {kind!r} is not known; allowed: probe, camera")


def load_calibration(path: Path, *, robot: str) -> ProbeCalibration | CameraCalibration:
    try:
        document = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise CalibrationError(f"{path}: {error}") from error
    return parse_calibration(document, robot=robot)
