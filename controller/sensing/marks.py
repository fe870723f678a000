"""The scan region as a person clicks it on the depth image: two pixels → two points on the back → a ``ScanRegion``.

The console shows one depth image of the patient (a ``DepthSnapshot``); the technician clicks the start (lowest
vertebra to scan, default L5) and the end (highest, default T1). Each click is deprojected through the camera's
intrinsics and its extrinsic calibration into the robot frame. A click may land on a missing pixel of a real
depth camera (dropout, a grazing flank), so the depth is the median of the valid depths in a small window around
it; a window with none is refused ("click on the back"). Whether the marks lie on the fitted back is checked
when the scan is planned (``controller.scan.geometry``), before the robot moves.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt

from controller.errors import RegionError
from controller.sensing.region import LEVELS, ScanRegion
from controller.sensing.surface import CameraIntrinsics
from controller.types import FloatArray

DEPTH_WINDOW_PX = 2  # the depth of a click: median of the valid depths within ±2 px (a 5 × 5 window)
SNAPSHOT_SCHEMA = "sonospine.depth-snapshot/1"


class MarkRefused(RegionError):
    """A click (or a level) for the region is not usable: ``field`` names which of the marks, ``value`` is what was
    given, ``reason`` what is wrong and what to do."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        super().__init__(f"{field}={_shown(value)}: {reason}")
        self.field, self.value, self.reason = field, value, reason


@dataclass(frozen=True)
class DepthSnapshot:
    """One depth image of the back as the console shows it, with what is needed to deproject a click."""

    depth_m: npt.NDArray[np.float32]  # (rows, columns) [m] along the optical axis; NaN where the camera saw nothing
    intrinsics: CameraIntrinsics
    T_robot_camera: FloatArray  # (4, 4) the camera's extrinsic calibration (optical frame in the robot frame)
    camera: str

    @property
    def width_px(self) -> int:
        return int(self.depth_m.shape[1])

    @property
    def height_px(self) -> int:
        return int(self.depth_m.shape[0])

    def to_npz(self) -> bytes:
        k = self.intrinsics
        buffer = io.BytesIO()
        np.savez_compressed(
            buffer,
            schema=np.array(SNAPSHOT_SCHEMA),
            depth_m=self.depth_m.astype(np.float32),
            intrinsics=np.array([k.width_px, k.height_px, k.fx_px, k.fy_px, k.cx_px, k.cy_px], dtype=float),
            T_robot_camera=np.asarray(self.T_robot_camera, dtype=float),
            camera=np.array(self.camera),
        )
        return buffer.getvalue()

    @classmethod
    def from_npz(cls, data: bytes) -> DepthSnapshot:
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                if str(z["schema"]) != SNAPSHOT_SCHEMA:
                    raise RegionError(f"depth snapshot schema {str(z['schema'])!r}; expected {SNAPSHOT_SCHEMA!r}")
                w, h, fx, fy, cx, cy = (float(v) for v in z["intrinsics"])
                return cls(
                    np.asarray(z["depth_m"], dtype=np.float32),
                    CameraIntrinsics(int(w), int(h), fx, fy, cx, cy),
                    np.asarray(z["T_robot_camera"], dtype=float),
                    str(z["camera"]),
                )
        except (OSError, KeyError, ValueError) as error:
            raise RegionError(f"the depth snapshot cannot be read: {error}") from error

    def colourised_rgb(self) -> npt.NDArray[np.uint8]:
        """(rows, columns, 3) an image for a person: near = bright (warm), far = dark, missing = black."""
        z = self.depth_m.astype(float)
        valid = np.isfinite(z) & (z > 0)
        rgb = np.zeros((*z.shape, 3), dtype=np.uint8)
        if not valid.any():
            return rgb
        near, far = np.percentile(z[valid], [1.0, 99.0])
        t = np.clip((far - z[valid]) / max(far - near, 1e-6), 0.0, 1.0)  # 1 = nearest
        # A warm ramp (black → red → yellow → white): brightness follows nearness, so the back stands out.
        rgb[valid, 0] = np.rint(255 * np.clip(3 * t, 0, 1)).astype(np.uint8)
        rgb[valid, 1] = np.rint(255 * np.clip(3 * t - 1, 0, 1)).astype(np.uint8)
        rgb[valid, 2] = np.rint(255 * np.clip(3 * t - 2, 0, 1)).astype(np.uint8)
        return rgb


def region_from_marks(
    snapshot: DepthSnapshot,
    start_px: tuple[float, float],
    end_px: tuple[float, float],
    start_level: str = "L5",
    end_level: str = "T1",
    marked_by: str = "technician",
) -> ScanRegion:
    """The region of two clicks ``(column, row)`` on ``snapshot``; ``MarkRefused`` names the mark that is wrong."""
    for name, level in (("start_level", start_level), ("end_level", end_level)):
        if level not in LEVELS:
            raise MarkRefused(name, level, "not a vertebral level; allowed: C1–C7, T1–T12, L1–L5, S1")
    if LEVELS.index(start_level) <= LEVELS.index(end_level):
        raise MarkRefused(
            "start_level",
            start_level,
            f"not below end_level={end_level!r}: the start must be the lower (caudal) level, the sweep runs from the "
            "waist towards the neck; choose the levels again",
        )
    start = point_of_click(snapshot, start_px, "start_px")
    end = point_of_click(snapshot, end_px, "end_px")
    try:
        return ScanRegion(start, end, start_level, end_level, marked_by)
    except RegionError as error:  # the points themselves (too close, too far apart): the second click is redone
        raise MarkRefused("end_px", end_px, str(error)) from error


def point_of_click(snapshot: DepthSnapshot, px: tuple[float, float], field: str) -> tuple[float, float, float]:
    """The robot-frame point [m] under the pixel ``px`` = (column, row) of ``snapshot``."""
    col, row = _pixel(snapshot, px, field)
    r = DEPTH_WINDOW_PX
    window = snapshot.depth_m[max(row - r, 0) : row + r + 1, max(col - r, 0) : col + r + 1].astype(float)
    depths = window[np.isfinite(window) & (window > 0)]
    if depths.size == 0:
        raise MarkRefused(
            field,
            px,
            f"the depth camera has no depth there (nothing seen within {r} px of the click): click on the back",
        )
    z = float(np.median(depths))
    k = snapshot.intrinsics
    p_camera = np.array([(col - k.cx_px) * z / k.fx_px, (row - k.cy_px) * z / k.fy_px, z, 1.0])
    p = np.asarray(snapshot.T_robot_camera, dtype=float) @ p_camera
    return float(p[0]), float(p[1]), float(p[2])


def _pixel(snapshot: DepthSnapshot, px: tuple[float, float], field: str) -> tuple[int, int]:
    try:
        col_f, row_f = (float(v) for v in px)
    except (TypeError, ValueError):
        raise MarkRefused(field, px, "must be [column, row], two numbers in pixels") from None
    w, h = snapshot.width_px, snapshot.height_px
    finite = bool(np.isfinite(col_f) and np.isfinite(row_f))
    col, row = (round(col_f), round(row_f)) if finite else (-1, -1)
    if not (0 <= col < w and 0 <= row < h):
        raise MarkRefused(field, px, f"outside the {w} × {h} depth image (columns 0–{w - 1}, rows 0–{h - 1})")
    return col, row


def _shown(value: Any) -> str:
    """A pixel as ``[column, row]``, anything else as its repr."""
    if isinstance(value, list | tuple):
        try:
            return "[" + ", ".join(f"{float(v):g}" for v in value) + "]"
        except (TypeError, ValueError):
            pass
    return repr(value)


class RegionDocument(TypedDict):
    """A region as it travels in the worker's parameters (``params["region"]``) and the scan's events."""

    start_world_m: list[float]
    end_world_m: list[float]
    start_level: str
    end_level: str
    marked_by: str


def region_to_json(region: ScanRegion) -> RegionDocument:
    return RegionDocument(
        start_world_m=[float(v) for v in region.start_world_m],
        end_world_m=[float(v) for v in region.end_world_m],
        start_level=region.start_level,
        end_level=region.end_level,
        marked_by=region.marked_by,
    )
