from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from ft300_peer import STREAM_REQUEST, FT300Peer, frame, wait_until

from controller.errors import FT300Error
from controller.robots.ft300 import FrameParser, FT300Config, FT300Sensor, crc16_modbus
from controller.robots.ft300.protocol import write_register_request


class FakeClock:
    """Driver time the test moves by hand; ``sleep`` also yields for real so the peer thread can answer."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s
        time.sleep(0.0005)


@pytest.fixture
def peer() -> Iterator[FT300Peer]:
    p = FT300Peer()
    yield p
    p.close()


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def sensor(peer: FT300Peer, clock: FakeClock) -> Iterator[FT300Sensor]:
    s = FT300Sensor(FT300Config(port=peer.port), clock=clock, sleep=clock.sleep)
    s.start()
    yield s
    s.stop()


def deliver(peer: FT300Peer, sensor: FT300Sensor, data: bytes, frames: int) -> None:
    """Send bytes holding ``frames`` good frames and poll until the driver has them all."""
    before = sensor.poll()
    seq0 = 0 if before is None else before.seq
    peer.send(data)
    wait_until(lambda: (s := sensor.poll()) is not None and s.seq >= seq0 + frames)


def test_crc_matches_the_modbus_check_value_and_robotiqs_stream_request() -> None:
    assert crc16_modbus(b"123456789") == 0x4B37
    assert write_register_request(410, 0x0200) == bytes.fromhex("09 10 01 9A 00 01 02 02 00 CD CA")
    assert write_register_request(410, 0x0200) == STREAM_REQUEST


def test_parser_decodes_scaling_and_sign() -> None:
    parser = FrameParser()
    (f,) = parser.feed(frame((1234, -1, -32768, 32767, -500, 7)))
    assert f.wrench() == pytest.approx((12.34, -0.01, -327.68, 32.767, -0.5, 0.007))


def test_parser_resyncs_after_garbage_corruption_and_truncation() -> None:
    good = [frame((k, 2 * k, -k, k, 0, -k)) for k in range(1, 6)]
    corrupted = bytearray(good[1])
    corrupted[7] ^= 0x40
    stream = b"\x09\x10\x20\x4e\x01" + good[0] + bytes(corrupted) + good[2][:9] + good[3] + good[4]
    parser = FrameParser()
    frames = [f for b in stream for f in parser.feed(bytes([b]))]  # one byte at a time: worst-case splits
    assert [f.counts[0] for f in frames] == [1, 4, 5]
    assert parser.crc_errors >= 2 and parser.bytes_skipped > 0


def test_start_requests_the_stream_over_modbus_and_waits_for_a_frame(peer: FT300Peer, sensor: FT300Sensor) -> None:
    assert peer.streaming and peer.jams == 1  # a jam first, in case the sensor was left streaming
    sample = sensor.poll()
    assert sample is not None and sample.seq == 1


def test_start_fails_clearly_when_the_sensor_never_answers(clock: FakeClock) -> None:
    mute = FT300Peer(answers=False)
    try:
        s = FT300Sensor(FT300Config(port=mute.port, start_timeout_s=0.2), clock=clock, sleep=clock.sleep)
        with pytest.raises(FT300Error, match=r"did not start streaming within 0\.2 s"):
            s.start()
        s.stop()
    finally:
        mute.close()


def test_frames_become_samples_with_rising_seq(peer: FT300Peer, sensor: FT300Sensor) -> None:
    deliver(peer, sensor, frame((500, 0, -250, 0, 100, 0)) + frame((600, 0, 0, 0, 0, 0)), 2)
    sample = sensor.poll()
    assert sample is not None and sample.seq == 3
    assert sample.wrench_sensor == pytest.approx((6.0, 0, 0, 0, 0, 0))
    assert sensor.poll() is sample  # nothing new: same sample, same seq (the safety layer sees it as stale)


def test_corrupted_frames_are_dropped_and_counted(peer: FT300Peer, sensor: FT300Sensor) -> None:
    bad = bytearray(frame((9999, 0, 0, 0, 0, 0)))
    bad[14] ^= 0xFF  # CRC byte
    deliver(peer, sensor, bytes(bad) + frame((100, 0, 0, 0, 0, 0)), 1)
    sample = sensor.poll()
    assert sample is not None and sample.wrench_sensor[0] == pytest.approx(1.0)
    assert sensor.health().crc_errors == 1


def test_zeroing_removes_the_bias(peer: FT300Peer, sensor: FT300Sensor) -> None:
    with pytest.raises(FT300Error, match="needs 20 fresh samples"):
        sensor.zero()
    deliver(peer, sensor, frame((150, -30, 1000, 5, -5, 10)) * 20, 20)
    assert sensor.zero() == pytest.approx((1.5, -0.3, 10.0, 0.005, -0.005, 0.01))
    deliver(peer, sensor, frame((150, -30, 1200, 5, -5, 10)), 1)
    sample = sensor.poll()
    assert sample is not None and sample.wrench_sensor == pytest.approx((0, 0, 2.0, 0, 0, 0), abs=1e-9)


def test_rate_check_and_stale_detection(peer: FT300Peer, sensor: FT300Sensor, clock: FakeClock) -> None:
    for _ in range(100):  # 100 Hz for a second
        clock.t += 0.01
        deliver(peer, sensor, frame((0, 0, 100, 0, 0, 0)), 1)
    health = sensor.health()
    assert health.rate_hz == pytest.approx(100.0, abs=1.0) and health.rate_ok and not health.stale

    for k in range(100):  # every other frame dropped: 50 Hz
        clock.t += 0.01
        if k % 2 == 0:
            deliver(peer, sensor, frame((0, 0, 100, 0, 0, 0)), 1)
    health = sensor.health()
    assert health.rate_hz == pytest.approx(50.0, abs=1.0) and not health.rate_ok

    clock.t += 0.06  # silence longer than stale_after_s
    health = sensor.health()
    assert health.stale and not health.healthy and health.age_s == pytest.approx(0.07)


def test_saturated_samples_are_flagged(peer: FT300Peer, sensor: FT300Sensor) -> None:
    deliver(peer, sensor, frame((0, 0, 30000, 0, 0, 0)), 1)
    sample = sensor.poll()
    assert sample is not None and sample.saturated
    deliver(peer, sensor, frame((0, 0, 29000, 0, 0, 0)), 1)
    sample = sensor.poll()
    assert sample is not None and not sample.saturated


def test_stop_jams_the_stream_and_releases_the_port(peer: FT300Peer, sensor: FT300Sensor) -> None:
    sensor.stop()
    wait_until(lambda: not peer.streaming)
    assert peer.jams == 2
    sensor.stop()  # twice is fine
    with pytest.raises(FT300Error, match="before start"):
        sensor.poll()
