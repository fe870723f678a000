"""The RealSense driver against a fake with pyrealsense2's API (no camera on this machine), and that API's names
checked against the real pyrealsense2 module, so the fake cannot drift from what the driver will meet."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from controller.errors import ConfigError, SurfaceError
from controller.sensing.realsense import RealSenseCamera, RealSenseConfig
from controller.sensing.surface import deproject

SCALE_M = 0.001  # the D400's default depth unit


class _Frame:
    def __init__(self, raw: np.ndarray) -> None:
        self.raw = raw

    def get_data(self) -> np.ndarray:
        return self.raw

    def __bool__(self) -> bool:
        return True


class _Filter:
    def __init__(self, log: list[str], name: str) -> None:
        self.log, self.name = log, name

    def process(self, frame: _Frame) -> _Frame:
        self.log.append(self.name)
        return frame


class FakeRs:
    """The part of pyrealsense2 the driver uses, with one D435 attached (or none)."""

    def __init__(self, serials: tuple[str, ...] = ("123456789",), refuse_stream: bool = False) -> None:
        self.serials, self.refuse_stream, self.filters_run, self.started_with = serials, refuse_stream, [], None
        self.stream = SimpleNamespace(depth="stream.depth")
        self.format = SimpleNamespace(z16="format.z16")
        self.camera_info = SimpleNamespace(serial_number="camera_info.serial_number")
        fake = self

        class Config:
            def __init__(self) -> None:
                self.device: str | None = None
                self.streams: list[tuple[Any, ...]] = []

            def enable_device(self, serial: str) -> None:
                self.device = serial

            def enable_stream(self, *args: Any) -> None:
                self.streams.append(args)

        class Pipeline:
            def start(self, config: Config) -> Any:
                if fake.refuse_stream:
                    raise RuntimeError("Couldn't resolve requests")
                fake.started_with = config
                _, width, height, _, _ = config.streams[0]
                self.shape = (height, width)
                intrinsics = SimpleNamespace(width=width, height=height, fx=420.0, fy=421.0, ppx=width / 2 - 0.3,
                                             ppy=height / 2 + 0.2)  # fmt: skip
                sensor = SimpleNamespace(get_depth_scale=lambda: SCALE_M)
                stream = SimpleNamespace(
                    as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=lambda: intrinsics)
                )
                return SimpleNamespace(
                    get_device=lambda: SimpleNamespace(first_depth_sensor=lambda: sensor),
                    get_stream=lambda which: stream,
                )

            def wait_for_frames(self, timeout_ms: int) -> Any:
                raw = np.full(self.shape, 612, np.uint16)  # a flat back 0.612 m away
                raw[:10, :10] = 0  # no return in one corner
                return SimpleNamespace(get_depth_frame=lambda: _Frame(raw))

            def stop(self) -> None:
                fake.stopped = True

        self.config, self.pipeline = Config, Pipeline
        self.spatial_filter = lambda: _Filter(self.filters_run, "spatial")
        self.temporal_filter = lambda: _Filter(self.filters_run, "temporal")
        self.hole_filling_filter = lambda: _Filter(self.filters_run, "hole_filling")

    def context(self) -> Any:
        devices = [SimpleNamespace(get_info=lambda key, s=s: s) for s in self.serials]
        return SimpleNamespace(query_devices=lambda: devices)


def test_a_frame_comes_in_metres_with_the_devices_own_intrinsics_missing_pixels_nan_and_the_robot_clock() -> None:
    rs = FakeRs()
    camera = RealSenseCamera(RealSenseConfig(serial="123456789"), clock=lambda: 42.5, rs=rs)
    camera.start()
    frame = camera.capture()
    camera.stop()
    assert rs.started_with.device == "123456789"
    assert rs.started_with.streams == [("stream.depth", 848, 480, "format.z16", 30)]
    assert frame.depth_m.shape == (480, 848) and frame.depth_m.dtype == np.float32
    assert np.isnan(frame.depth_m[:10, :10]).all() and np.allclose(frame.depth_m[100:, 100:], 0.612)
    assert frame.intrinsics.fx_px == 420.0 and frame.intrinsics.cx_px == pytest.approx(423.7)
    assert frame.time_s == 42.5 and frame.camera == "realsense:123456789"
    assert rs.filters_run == ["spatial", "temporal", "hole_filling"]
    points = deproject(frame)
    assert len(points) == 480 * 848 - 100 and np.allclose(points[:, 2], 0.612)


def test_no_camera_the_wrong_serial_or_an_unoffered_stream_is_refused_before_anything_moves() -> None:
    with pytest.raises(SurfaceError, match="no RealSense camera is connected"):
        RealSenseCamera(RealSenseConfig(), rs=FakeRs(serials=())).start()
    with pytest.raises(SurfaceError, match="no RealSense with serial '999'; connected: 123456789"):
        RealSenseCamera(RealSenseConfig(serial="999"), rs=FakeRs()).start()
    with pytest.raises(SurfaceError, match="did not start depth 848×480 at 30"):
        RealSenseCamera(RealSenseConfig(), rs=FakeRs(refuse_stream=True)).start()
    with pytest.raises(SurfaceError, match="before start"):
        RealSenseCamera(RealSenseConfig(), rs=FakeRs()).capture()


def test_modes_the_camera_does_not_offer_are_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="700×500 is not a D400 mode"):
        RealSenseConfig(width_px=700, height_px=500)
    with pytest.raises(ConfigError, match="fps=25"):
        RealSenseConfig(fps=25)


def test_the_fakes_api_is_pyrealsense2s() -> None:
    rs = pytest.importorskip("pyrealsense2")
    for name in ("context", "config", "pipeline", "spatial_filter", "temporal_filter", "hole_filling_filter"):
        assert callable(getattr(rs, name)), name
    assert hasattr(rs.stream, "depth") and hasattr(rs.format, "z16") and hasattr(rs.camera_info, "serial_number")
    for method in ("enable_device", "enable_stream"):
        assert hasattr(rs.config, method), method
    for method in ("start", "wait_for_frames", "stop"):
        assert hasattr(rs.pipeline, method), method
    assert hasattr(rs.depth_frame, "get_data") and hasattr(rs.depth_sensor, "get_depth_scale")
    assert hasattr(rs.video_stream_profile, "get_intrinsics") and hasattr(rs.intrinsics, "ppx")
