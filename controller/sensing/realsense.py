"""An Intel RealSense depth camera (D415/D435/D455) as the ``DepthCamera`` above the table, through ``pyrealsense2``.

Optional extra: ``pip install '.[realsense]'``. The depth stream (``z16``) is started at the configured size and
rate; the device's depth scale turns its units into metres and the stream's own intrinsics (read from the device,
never assumed) go with each frame, so ``deproject`` and the camera's extrinsic calibration apply as to the
simulated camera. Librealsense's post-processing — spatial edge-preserving smoothing, temporal averaging, hole
filling — is on by default, as Intel recommends for static scenes; a patient lying still for the surface capture
is one. Zero depth (no return) becomes NaN, the surface fit's "missing pixel". A frame is stamped with the
robot's clock when it is taken from the pipeline (the camera's own timestamps are on its clock, not ours).

No camera, the wrong serial number or a stream the camera does not offer: ``start`` raises ``SurfaceError`` naming
what was asked and what is connected, before the arm moves. ``rs`` can be given (the tests pass a fake with
pyrealsense2's API; real hardware is not on this machine).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.errors import ConfigError, SurfaceError
from controller.sensing.surface import CameraIntrinsics, DepthFrame

# Depth modes the D400 series offers at 30 frames/s (width, height); others may not start.
DEPTH_MODES = ((424, 240), (480, 270), (640, 360), (640, 480), (848, 480), (1280, 720))
FRAME_RATES = (6, 15, 30, 60, 90)


@dataclass(frozen=True)
class RealSenseConfig:
    serial: str | None = None  # None: the only camera connected
    width_px: int = 848  # the D435's best depth resolution (Intel's tuning guide)
    height_px: int = 480
    fps: int = 30
    post_processing: bool = True
    frame_timeout_ms: int = 2000

    def __post_init__(self) -> None:
        if (self.width_px, self.height_px) not in DEPTH_MODES:
            modes = ", ".join(f"{w}×{h}" for w, h in DEPTH_MODES)
            raise ConfigError(f"realsense depth {self.width_px}×{self.height_px} is not a D400 mode; allowed: {modes}")
        if self.fps not in FRAME_RATES:
            raise ConfigError(f"realsense fps={self.fps}; allowed: {', '.join(map(str, FRAME_RATES))}")
        if not 100 <= self.frame_timeout_ms <= 30_000:
            raise ConfigError(f"realsense frame_timeout_ms={self.frame_timeout_ms}; allowed 100–30000 ms")


def _pyrealsense2() -> Any:
    try:
        import pyrealsense2 as rs  # type: ignore[import-not-found,unused-ignore]
    except ImportError as e:
        raise SurfaceError("the RealSense camera needs pyrealsense2: pip install '.[realsense]'") from e
    return rs


class RealSenseCamera:
    """``DepthCamera`` over a RealSense's depth stream."""

    def __init__(
        self, config: RealSenseConfig, clock: Callable[[], float] = time.monotonic, rs: Any | None = None
    ) -> None:
        self.config = config
        self.name = f"realsense:{config.serial or 'any'}"
        self._clock = clock
        self._rs = rs
        self._pipeline: Any = None
        self._scale_m = 0.0
        self._intrinsics: CameraIntrinsics | None = None
        self._filters: list[Any] = []

    def start(self) -> None:
        rs = self._rs if self._rs is not None else _pyrealsense2()
        self._rs = rs
        c = self.config
        connected = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if not connected:
            raise SurfaceError("no RealSense camera is connected (check the USB 3 cable and `rs-enumerate-devices`)")
        if c.serial is not None and c.serial not in connected:
            raise SurfaceError(f"no RealSense with serial {c.serial!r}; connected: {', '.join(connected)}")
        config = rs.config()
        if c.serial is not None:
            config.enable_device(c.serial)
        config.enable_stream(rs.stream.depth, c.width_px, c.height_px, rs.format.z16, c.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as e:
            raise SurfaceError(
                f"the RealSense did not start depth {c.width_px}×{c.height_px} at {c.fps} frames/s: {e}"
            ) from e
        self._scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        k = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        self._intrinsics = CameraIntrinsics(int(k.width), int(k.height), float(k.fx), float(k.fy), k.ppx, k.ppy)
        if c.post_processing:
            self._filters = [rs.spatial_filter(), rs.temporal_filter(), rs.hole_filling_filter()]
        self._pipeline = pipeline

    def capture(self) -> DepthFrame:
        if self._pipeline is None or self._intrinsics is None:
            raise SurfaceError(f"{self.name}: capture() before start()")
        try:
            frames = self._pipeline.wait_for_frames(self.config.frame_timeout_ms)
        except RuntimeError as e:
            raise SurfaceError(f"{self.name}: no depth frame in {self.config.frame_timeout_ms} ms ({e})") from e
        taken_s = self._clock()
        depth = frames.get_depth_frame()
        if not depth:
            raise SurfaceError(f"{self.name}: the frame set held no depth frame")
        for f in self._filters:
            depth = f.process(depth)
        raw = np.asanyarray(depth.get_data())
        depth_m = raw.astype(np.float32) * np.float32(self._scale_m)
        depth_m[raw == 0] = np.nan  # no return: a missing pixel
        return DepthFrame(depth_m, self._intrinsics, taken_s, self.name)

    def stop(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
            self._pipeline = None
