"""``sonospine sim us-server``: its own process serves simulated frames over OpenIGTLink; the ``igtl`` source takes
them as it would take PLUS Server's."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from controller.sensing.calibration import ProbeCalibration
from controller.sensing.igtl_source import IgtlSourceConfig, IgtlUltrasoundSource
from controller.sensing.ultrasound import UltrasoundImage
from controller.world.config import DEFAULT_PHANTOM_SPEC

ROOT = Path(__file__).resolve().parents[2]
STARTUP_S = 180.0  # imports, building the phantom and the renderer, on a shared machine
WAIT_S = 60.0


def start_server(*options: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", "from cli.app import main; main()", "sim", "us-server",
         "--phantom", str(DEFAULT_PHANTOM_SPEC), "--port", "0", "--duration-s", "120", *options],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


@pytest.fixture
def server() -> Iterator[tuple[subprocess.Popen[str], dict[str, object]]]:
    process = start_server("--rate-hz", "10", "--pose", "sweep", "--speed", "20")
    try:
        assert process.stdout is not None
        line = process.stdout.readline()  # blocks until it listens (or dies: then the line is empty)
        assert line, f"us-server did not start: {process.stderr.read() if process.stderr else ''}"
        yield process, json.loads(line)
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_the_streamer_serves_timestamped_frames_the_igtl_source_receives(
    server: tuple[subprocess.Popen[str], dict[str, object]],
) -> None:
    process, hello = server
    listening = hello["listening"]
    assert isinstance(listening, dict) and hello["device_name"] == "Image_Reference"
    assert "sweep on the skin" in str(hello["pose"])
    source = IgtlUltrasoundSource(
        IgtlSourceConfig(port=int(listening["port"]), frame_rate_hz=10.0, connect_timeout_s=WAIT_S),
        ProbeCalibration("r1", "sim"),
    )
    source.start()
    images: list[UltrasoundImage] = []
    try:
        deadline = time.monotonic() + WAIT_S
        while len(images) < 12 and time.monotonic() < deadline:
            images.extend(source.poll(time.time()))
            time.sleep(0.02)
        assert len(images) >= 12, f"{len(images)} frames in {WAIT_S} s; problems: {dict(source.problems)}"
        assert source.problems["device"] == source.problems["size"] == source.problems["type"] == 0
        for image in images:
            assert image.pixels.shape == (480, 640) and image.pixels.dtype == np.uint8
            assert image.pixels.mean() > 1.0  # a B-mode image, not a blank frame
            assert image.time_s <= image.received_s + 1e-3  # stamped when taken (the same host's clock)
        stamps = np.array([i.time_s for i in images])
        intervals = np.diff(stamps)
        assert np.all(intervals > 0)
        # Frames are taken on a 10 Hz schedule (stamped when each is really taken, so single intervals jitter):
        # never faster on average; late ones are skipped, not bunched, and each skip is a seq gap (a drop).
        assert (stamps[-1] - stamps[0]) / (len(stamps) - 1) > 0.095
        seqs = np.array([i.seq for i in images])
        expected_steps = np.where(intervals > 0.15, np.round(intervals / 0.1), 1).astype(int)
        np.testing.assert_array_equal(np.diff(seqs), expected_steps)
        stats = source.stats()
        assert stats.frames >= 12 and 0.0 < stats.rate_hz <= 11.0
        assert 0.0 <= stats.latency_ms_median < 5000.0
        # The probe moves: a sweep's frames differ.
        assert np.abs(images[0].pixels.astype(int) - images[-1].pixels.astype(int)).mean() > 1.0
    finally:
        source.close()
    assert process.poll() is None  # still serving


def test_a_level_the_phantom_does_not_have_is_refused_with_the_allowed_ones() -> None:
    process = start_server("--pose", "fixed", "--level", "C9")
    _, err = process.communicate(timeout=STARTUP_S)
    assert process.returncode == 2
    assert "level 'C9' is not in this phantom; allowed: T1" in err


def test_bench_igtl_times_frames_from_the_streamers_stamp_to_the_detectors_result() -> None:
    done = subprocess.run(
        [sys.executable, "-c", "from cli.app import main; main()", "bench", "igtl", "--frames", "10"],
        cwd=ROOT, capture_output=True, text=True, timeout=STARTUP_S + 120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["frames"] == 10
    received, detected = result["stamp_to_received_ms"], result["stamp_to_detected_ms"]
    assert 0.0 < received["median"] <= received["p99"]
    assert detected["median"] > received["median"]  # the detector's time comes on top of the wire's
