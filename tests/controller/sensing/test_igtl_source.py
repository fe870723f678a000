"""The ``igtl`` ultrasound source against pyigtl's own server (an independent sender, as PLUS Server would be)."""

from __future__ import annotations

import signal
import socket
import time
from collections.abc import Callable, Iterator

import numpy as np
import pyigtl
import pytest

from controller.errors import ConfigError, UltrasoundSourceError
from controller.sensing.calibration import DETECTOR_HEIGHT_PX, DETECTOR_WIDTH_PX, ProbeCalibration
from controller.sensing.igtl_source import IgtlSourceConfig, IgtlUltrasoundSource
from controller.sensing.ultrasound import UltrasoundImage, UltrasoundSource

WAIT_S = 20.0  # generous: the machine is shared; tests assert on content, never on timing


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def plus() -> Iterator[pyigtl.OpenIGTLinkServer]:
    """pyigtl's server on a free loopback port (it installs SIGTERM/SIGINT handlers: put pytest's back after)."""
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    server = pyigtl.OpenIGTLinkServer(port=free_port(), local_server=True)
    try:
        yield server
    finally:
        server.stop()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def wait_until(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def source_for(
    server: pyigtl.OpenIGTLinkServer, calibration: ProbeCalibration, **config: object
) -> IgtlUltrasoundSource:
    source = IgtlUltrasoundSource(IgtlSourceConfig(port=server.port, **config), calibration)  # type: ignore[arg-type]
    source.start()
    wait_until(lambda: server.is_connected() and source.connected, "the source to connect")
    return source


def send(server: pyigtl.OpenIGTLinkServer, pixels: np.ndarray, stamp_s: float, device: str = "Image_Reference") -> None:
    server.send_message(pyigtl.ImageMessage(pixels, timestamp=stamp_s, device_name=device), wait=True)


def collect(source: IgtlUltrasoundSource, count: int, robot_clock: Callable[[], float]) -> list[UltrasoundImage]:
    images: list[UltrasoundImage] = []

    def more() -> bool:
        images.extend(source.poll(robot_clock()))
        return len(images) >= count

    wait_until(more, f"{count} frames")
    return images


def frame(rows: int, cols: int, seed: int, dtype: type = np.uint8) -> np.ndarray:
    top = 255 if dtype == np.uint8 else 4095
    return np.random.default_rng(seed).integers(0, top + 1, size=(1, rows, cols)).astype(dtype)


def test_8_and_16_bit_frames_arrive_whole_with_their_own_timestamps_on_the_robot_clock(
    plus: pyigtl.OpenIGTLinkServer,
) -> None:
    calibration = ProbeCalibration("r1", "p1", width_px=320, height_px=200, spacing_lateral_mm=0.25)
    source = source_for(plus, calibration, frame_rate_hz=10.0)
    assert isinstance(source, UltrasoundSource)
    robot_t0 = 1000.0 - time.time()  # the robot clock reads wall − ~1.7e9 + 1000: any offset must be mapped
    try:
        t0 = time.time() - 1.0
        sent = [frame(200, 320, 1), frame(200, 320, 2, np.uint16), frame(200, 320, 3)]
        stamps = [t0, t0 + 0.1, t0 + 0.2]
        for pixels, stamp in zip(sent, stamps, strict=True):
            send(plus, pixels, stamp)
        assert source.ready()
        images = collect(source, 3, lambda: time.time() + robot_t0)
        for image, pixels, stamp in zip(images, sent, stamps, strict=True):
            assert image.pixels.dtype == pixels.dtype and image.pixels.shape == (200, 320)
            np.testing.assert_array_equal(image.pixels, pixels[0])
            # the scanner's stamp, mapped onto the robot clock (float32-free: pyigtl keeps ns in the fraction)
            assert image.time_s == pytest.approx(stamp + robot_t0, abs=2e-3)
            assert image.time_s < image.received_s
        assert [i.seq for i in images] == [0, 1, 2]
        stats = source.stats()
        assert stats.frames == 3 and stats.dropped == 0
        assert stats.latency_ms_median >= 899.0  # the median frame was stamped 0.9 s before it was sent
    finally:
        source.close()


def test_frames_pass_through_the_calibration_onto_the_detector_grid(plus: pyigtl.OpenIGTLinkServer) -> None:
    """A scanner at 0.25 mm/px, 320 × 240: a bright pixel at probe (x, z) lands where the detector grid has it."""
    calibration = ProbeCalibration("r1", "p1", width_px=320, height_px=240, spacing_lateral_mm=0.25,
                                   spacing_axial_mm=0.25, origin_col=159.5)  # fmt: skip
    source = source_for(plus, calibration)
    try:
        pixels = np.zeros((1, 240, 320), dtype=np.uint8)
        pixels[0, 99:101, 199:201] = 255  # a 2 × 2 px blob centred on col 199.5, row 99.5
        send(plus, pixels, time.time())
        (image,) = collect(source, 1, time.time)
        detector = calibration.resampler()(image.pixels)
        assert detector.shape == (DETECTOR_HEIGHT_PX, DETECTOR_WIDTH_PX)
        x_mm, z_mm = calibration.pixel_to_probe_mm(199.5, 99.5)
        row, col = np.unravel_index(np.argmax(detector), detector.shape)
        assert (col - (DETECTOR_WIDTH_PX - 1) / 2) * 0.125 == pytest.approx(float(x_mm), abs=0.25)
        assert (row + 0.5) * 0.125 == pytest.approx(float(z_mm), abs=0.25)
    finally:
        source.close()


@pytest.mark.parametrize(
    ("pixels", "reason", "words"),
    [
        (np.zeros((1, 40, 64, 3), np.uint8), "components", "3 components per pixel"),
        (np.zeros((1, 40, 64), np.float32), "type", "pixel type float32; allowed: uint8, uint16"),
        (np.zeros((1, 40, 64), np.int16), "type", "pixel type int16"),
        (np.zeros((1, 30, 64), np.uint8), "size", "64×30 px; the probe calibration (version 1) is for 64×40 px"),
        (np.zeros((3, 40, 64), np.uint8), "volume", "i×j×k = 64×40×3"),
    ],
)
def test_unusable_frames_are_dropped_with_the_reason_and_ready_says_why(
    plus: pyigtl.OpenIGTLinkServer, pixels: np.ndarray, reason: str, words: str
) -> None:
    source = source_for(plus, ProbeCalibration("r1", "p1", width_px=64, height_px=40))
    try:
        t0 = time.time()
        for n in range(5):
            send(plus, pixels, t0 + 0.1 * n)
        wait_until(lambda: source.problems[reason] == 5 or _raises(source), "five refusals")
        with pytest.raises(UltrasoundSourceError, match="first 5 frames were refused") as raised:
            source.ready()
        assert words in str(raised.value)
        assert source.poll(time.time()) == []
        assert source.stats().dropped == 5 and source.stats().frames == 0
    finally:
        source.close()


def _raises(source: IgtlUltrasoundSource) -> bool:
    try:
        source.ready()
    except UltrasoundSourceError:
        return True
    return False


def test_a_device_name_switch_and_backward_timestamps_drop_frames_without_raising(
    plus: pyigtl.OpenIGTLinkServer,
) -> None:
    source = source_for(plus, ProbeCalibration("r1", "p1", width_px=64, height_px=40), frame_rate_hz=10.0)
    try:
        t0 = time.time()
        good = frame(40, 64, 7)
        send(plus, good, t0)
        assert len(collect(source, 1, time.time)) == 1
        send(plus, good, t0 + 0.1, device="Image_Other")  # the stream switched device names
        send(plus, good, t0 - 5.0)  # the scanner's clock jumped back
        send(plus, good, t0)  # the same stamp again
        send(plus, frame(40, 64, 8), t0 + 0.2)  # back to normal: one period after the refused one
        images = collect(source, 1, time.time)
        assert len(images) == 1 and images[0].time_s == pytest.approx(t0 + 0.2, abs=2e-3)
        assert source.problems["device"] == 1 and source.problems["timestamp"] == 2
        assert "not after the previous frame's" in (source.last_problem or "")
        assert images[0].seq == 4  # 1 used + 3 refused before it: the seq gap is the drops
        assert source.ready()  # frames flow: one bad frame mid-scan does not end it
        assert source.stats().dropped == 3 and source.stats().frames == 2
    finally:
        source.close()


def test_gaps_in_the_scanner_stamps_count_as_dropped_frames(plus: pyigtl.OpenIGTLinkServer) -> None:
    source = source_for(plus, ProbeCalibration("r1", "p1", width_px=64, height_px=40), frame_rate_hz=10.0)
    try:
        t0 = time.time()
        for stamp in (t0, t0 + 0.1, t0 + 0.5):  # 0.2, 0.3, 0.4 never came
            send(plus, frame(40, 64, 1), stamp)
        images = collect(source, 3, time.time)
        assert [i.seq for i in images] == [0, 1, 5]
        assert source.stats().dropped == 3 and source.problems["gap"] == 3
    finally:
        source.close()


def test_a_server_that_stops_is_silence_and_one_that_comes_back_is_received_again() -> None:
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    port = free_port()
    source = IgtlUltrasoundSource(
        IgtlSourceConfig(port=port, connect_timeout_s=60.0), ProbeCalibration("r1", "p1", width_px=64, height_px=40)
    )
    source.start()
    try:
        assert not source.ready()  # nobody there yet: not ready, no error within the connect timeout
        for round_ in range(2):
            server = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
            try:
                wait_until(lambda s=server: s.is_connected() and source.connected, "the source to (re)connect")
                send(server, frame(40, 64, round_), time.time())
                assert len(collect(source, 1, time.time)) == 1
            finally:
                server.stop()
            wait_until(lambda: not source.connected, "the source to see the server gone")
            assert source.poll(time.time()) == []  # silence: the detector watchdog's business
    finally:
        source.close()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def test_no_server_is_a_clear_error_after_the_connect_timeout() -> None:
    source = IgtlUltrasoundSource(
        IgtlSourceConfig(port=free_port(), connect_timeout_s=0.3), ProbeCalibration("r1", "p1")
    )
    source.start()
    try:
        time.sleep(0.4)
        with pytest.raises(UltrasoundSourceError, match=r"no OpenIGTLink server answered in 0\.3 s"):
            source.ready()
    finally:
        source.close()


def test_an_image_body_pyigtl_cannot_decode_is_a_dropped_frame_not_an_error() -> None:
    """An IMAGE whose scalar type code is not OpenIGTLink's (99): dropped as undecodable; the next frame is used."""
    listener = socket.create_server(("127.0.0.1", 0))
    source = IgtlUltrasoundSource(
        IgtlSourceConfig(port=listener.getsockname()[1]), ProbeCalibration("r1", "p1", width_px=64, height_px=40)
    )
    source.start()
    try:
        peer, _ = listener.accept()
        t0 = time.time()
        broken = bytearray(pyigtl.ImageMessage(frame(40, 64, 1), timestamp=t0, device_name="Image_Reference").pack())
        broken[58 + 3] = 99  # header (58 bytes), then the image header's version (2), components (1), scalar type
        peer.sendall(bytes(broken))
        good = frame(40, 64, 2)
        peer.sendall(pyigtl.ImageMessage(good, timestamp=t0 + 0.1, device_name="Image_Reference").pack())
        (image,) = collect(source, 1, time.time)
        np.testing.assert_array_equal(image.pixels, good[0])
        assert source.problems["undecodable"] == 1 and image.seq == 1
        assert "KeyError" in (source.last_problem or "")
        peer.close()
    finally:
        source.close()
        listener.close()


def test_a_port_that_does_not_speak_openigtlink_is_refused_before_any_frame() -> None:
    """E.g. the address of a web server: what it sends does not parse as OpenIGTLink headers."""
    listener = socket.create_server(("127.0.0.1", 0))
    source = IgtlUltrasoundSource(
        IgtlSourceConfig(port=listener.getsockname()[1]), ProbeCalibration("r1", "p1", width_px=64, height_px=40)
    )
    source.start()
    try:
        peer, _ = listener.accept()
        peer.sendall(b"HTTP/1.1 400 Bad Request\r\n" + bytes(range(256)) * 2)
        wait_until(lambda: _raises(source), "the source to refuse the stream")
        with pytest.raises(UltrasoundSourceError, match="not an OpenIGTLink header"):
            source.ready()
        peer.close()
    finally:
        source.close()
        listener.close()


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("port", 0, "port=0 is not allowed"),
        ("device_name", "x" * 21, "1–20 bytes"),
        ("frame_rate_hz", 0.0, "frame_rate_hz=0.0"),
        ("host", "", "host is empty"),
    ],
)
def test_config_errors_name_the_field(field: str, value: object, words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        IgtlSourceConfig(**{field: value})  # type: ignore[arg-type]
