"""The tracked-frame stream to 3D Slicer, received with pyigtl's own client (what Slicer's OpenIGTLinkIF decodes)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pyigtl
import pytest

from controller.errors import ConfigError
from controller.interop.slicer_stream import (
    SlicerStream,
    SlicerStreamConfig,
    T_reference_image_mm,
    T_reference_probe_mm,
    open_slicer_stream,
)
from controller.sensing.calibration import ProbeCalibration

WAIT_S = 20.0


@pytest.fixture
def stream() -> Iterator[SlicerStream]:
    stream = open_slicer_stream(SlicerStreamConfig(enabled=True, port=0))
    assert stream is not None
    try:
        yield stream
    finally:
        stream.close()


def probe_pose(y_m: float, yaw_rad: float) -> np.ndarray:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [0.6, y_m, 0.3]
    return T


def receive(client: pyigtl.OpenIGTLinkClient, device: str) -> pyigtl.MessageBase:
    message = client.wait_for_message(device, timeout=WAIT_S)
    assert message is not None, f"no {device} message within {WAIT_S} s"
    return message


def test_slicer_receives_each_frame_with_its_pose_transform_and_timestamp(stream: SlicerStream) -> None:
    calibration = ProbeCalibration("r1", "p1", width_px=64, height_px=48, spacing_lateral_mm=0.3,
                                   spacing_axial_mm=0.2, origin_col=31.5)  # fmt: skip
    stream.state("approach", time.time())  # before Slicer connects: it still gets the state when it does
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=stream.port)
    try:
        deadline = time.monotonic() + WAIT_S
        while stream.clients == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert receive(client, "ScanState").string == "approach"  # type: ignore[attr-defined]
        stream.state("sweep", time.time())
        assert receive(client, "ScanState").string == "sweep"  # type: ignore[attr-defined]
        rng = np.random.default_rng(3)
        t0 = time.time()
        for n in range(3):
            pixels = rng.integers(0, 256, size=(48, 64), dtype=np.uint8)
            T_ref_probe_m = probe_pose(0.1 + 0.003 * n, 0.1 * n)
            T_ref_image = T_reference_image_mm(T_ref_probe_m, calibration.T_probe_image_mm())
            stamp = t0 + 0.1 * n
            stream.frame(pixels, T_ref_image, T_reference_probe_mm(T_ref_probe_m), stamp)
            image = receive(client, "Image_Reference")
            probe = receive(client, "ProbeToReference")
            got = np.asarray(image.image)  # type: ignore[attr-defined]
            assert got.shape == (1, 48, 64)  # one slice, i × j = columns × rows, as PLUS sends it
            np.testing.assert_array_equal(got[0], pixels)
            assert image.timestamp == pytest.approx(stamp, abs=1e-6)
            assert probe.timestamp == pytest.approx(stamp, abs=1e-6)
            matrix = np.asarray(image.ijk_to_world_matrix)  # type: ignore[attr-defined]
            np.testing.assert_allclose(matrix, T_ref_image, atol=1e-3)  # float32 on the wire, mm
            np.testing.assert_allclose(probe.matrix, T_reference_probe_mm(T_ref_probe_m), atol=1e-3)  # type: ignore[attr-defined]
            # The image-to-reference matrix puts a pixel where the calibration and the pose say it is.
            col, row = 40.0, 30.0
            x_mm, z_mm = calibration.pixel_to_probe_mm(col, row)
            expected = 1e3 * (T_ref_probe_m @ np.array([float(x_mm) / 1e3, 0.0, float(z_mm) / 1e3, 1.0]))[:3]
            np.testing.assert_allclose((matrix @ [col, row, 0.0, 1.0])[:3], expected, atol=1e-3)
        assert stream.frames == 3 and stream.dropped == 0
    finally:
        client.stop()


def test_the_stream_is_off_by_default_and_loopback_only_unless_allowed() -> None:
    assert open_slicer_stream(SlicerStreamConfig()) is None
    with pytest.raises(ConfigError, match=r"host='0\.0\.0\.0' is not a loopback address"):
        SlicerStreamConfig(enabled=True, host="0.0.0.0")
    SlicerStreamConfig(enabled=True, host="0.0.0.0", allow_remote=True)  # allowed when asked for
    with pytest.raises(ConfigError, match="image_device="):
        SlicerStreamConfig(image_device="")


def test_publishing_without_a_client_never_blocks(stream: SlicerStream) -> None:
    pixels = np.zeros((480, 640), dtype=np.uint8)
    t0 = time.perf_counter()
    for n in range(50):
        stream.frame(pixels, np.eye(4), np.eye(4), time.time() + n)
    assert time.perf_counter() - t0 < WAIT_S  # nothing is waited for (a blocking send would never return)
    assert stream.frames == 50
