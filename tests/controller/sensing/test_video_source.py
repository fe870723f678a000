"""The ``video`` source against a real video file written by OpenCV: a scanner's screen with the B-mode image in
one rectangle, read as a grabber delivers it (grey, cropped, stamped at capture), and each kind of bad set-up
refused before anything moves."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError, UltrasoundSourceError
from controller.sensing.calibration import ProbeCalibration
from controller.sensing.video_source import VideoSourceConfig, VideoUltrasoundSource

cv2 = pytest.importorskip("cv2")

SCREEN_W, SCREEN_H = 320, 240  # the scanner's whole screen as the grabber sees it
CROP = (40, 30, 160, 120)  # where its B-mode image sits: x, y, width, height
CALIBRATION = ProbeCalibration("lab-arm", "L12-5", width_px=160, height_px=120, spacing_lateral_mm=0.5)


def _screen(k: int) -> np.ndarray:
    """A colour screen: grey menus around the image; the image holds a bright bar that moves with ``k``."""
    screen = np.full((SCREEN_H, SCREEN_W, 3), (90, 40, 10), np.uint8)  # a blue-ish menu background (BGR)
    x, y, w, h = CROP
    image = np.zeros((h, w), np.uint8)
    image[:, (10 + 4 * k) % w : (10 + 4 * k) % w + 8] = 220
    screen[y : y + h, x : x + w] = image[:, :, None]
    return screen


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("grabber") / "scanner.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (SCREEN_W, SCREEN_H))
    assert writer.isOpened()
    for k in range(20):
        writer.write(_screen(k))
    writer.release()
    return path


def _wait_ready(source: VideoUltrasoundSource, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not source.ready():
        assert time.monotonic() < deadline, "no frame arrived"
        time.sleep(0.01)


def test_frames_arrive_grey_cropped_in_order_and_stamped_at_capture(video: Path) -> None:
    source = VideoUltrasoundSource(VideoSourceConfig(str(video), crop=CROP, frame_rate_hz=40.0), CALIBRATION)
    source.start()
    try:
        _wait_ready(source)
        robot_clock_offset_s = 1000.0  # the robot clock is not the wall clock; stamps are mapped onto it
        images = []
        deadline = time.monotonic() + 20.0
        while len(images) < 20 and time.monotonic() < deadline:
            now_s = time.time() + robot_clock_offset_s
            images += source.poll(now_s)
            time.sleep(0.02)
    finally:
        source.close()
    assert [im.seq for im in images] == list(range(20))
    assert all(im.pixels.dtype == np.uint8 and im.pixels.shape == (120, 160) for im in images)
    for k, im in enumerate(images):  # the image's content, not the menus: its bar where it was drawn
        start = (10 + 4 * k) % 160
        inside = np.zeros(160, bool)
        inside[start : start + 8] = True
        row = im.pixels[60].astype(float)
        assert row[inside].mean() > 180 and row[~inside].mean() < 20, (k, row[inside].mean(), row[~inside].mean())
    stamps = np.array([im.time_s for im in images])
    assert np.all(np.diff(stamps) > 0) and np.all(stamps <= np.array([im.received_s for im in images]))
    assert abs(float(np.median(np.diff(stamps))) - 1 / 40.0) < 0.015  # a file is read at the nominal rate
    stats = source.stats()
    assert stats.frames == 20 and stats.dropped == 0 and stats.rate_hz > 0


def test_a_grabber_that_cannot_be_opened_is_refused_with_the_reason(tmp_path: Path) -> None:
    source = VideoUltrasoundSource(VideoSourceConfig(str(tmp_path / "no-such-grabber.avi")), CALIBRATION)
    source.start()
    with pytest.raises(UltrasoundSourceError, match="could not be opened"):
        _wait_ready(source)
    source.close()


def test_a_crop_outside_the_screen_or_of_another_size_is_refused(video: Path) -> None:
    for crop, message in (
        ((200, 30, 160, 120), "reaches outside the grabbed 320×240"),
        ((40, 30, 100, 120), "100×120"),
    ):
        source = VideoUltrasoundSource(VideoSourceConfig(str(video), crop=crop), CALIBRATION)
        source.start()
        with pytest.raises(UltrasoundSourceError, match=message):
            _wait_ready(source)
        source.close()


def test_impossible_settings_name_the_field() -> None:
    with pytest.raises(ConfigError, match="frame_rate_hz=0"):
        VideoSourceConfig(0, frame_rate_hz=0.0)
    with pytest.raises(ConfigError, match="crop="):
        VideoSourceConfig(0, crop=(0, 0, 4, 4))
    with pytest.raises(ConfigError, match="device=99"):
        VideoSourceConfig(99)
