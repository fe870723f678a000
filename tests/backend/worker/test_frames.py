"""The frames file survives a torn last record (what a killed writer leaves)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.job import Frame
from controller.worker.frames import encode_frame, read_frames, write_frame


def _frame(i: int) -> Frame:
    rng = np.random.default_rng(i)
    T = np.eye(4)
    T[:3, 3] = (0.6, 0.01 * i, 0.4)
    return Frame(
        time_s=0.1 * i,
        image=rng.integers(0, 255, (48, 64), dtype=np.uint8),
        T_world_probe=T,
        wrench_world=np.array([0, 0, -10.0 - i, 0, 0, 0]),
        detection={"lateral_mm": 0.5 * i, "confidence": 0.9},
    )


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "frames.ssf"
    with path.open("wb") as f:
        for i in range(5):
            write_frame(f, _frame(i))
    frames = list(read_frames(path))
    assert len(frames) == 5
    np.testing.assert_array_equal(frames[3].image, _frame(3).image)
    np.testing.assert_allclose(frames[3].T_world_probe, _frame(3).T_world_probe)
    assert frames[4].wrench_world[2] == -14.0 and frames[2].detection == {"lateral_mm": 1.0, "confidence": 0.9}


def test_every_truncation_point_keeps_the_complete_records(tmp_path: Path) -> None:
    records = [encode_frame(_frame(i)) for i in range(3)]
    whole = b"".join(records)
    path = tmp_path / "frames.ssf"
    boundaries = np.cumsum([len(r) for r in records])
    for cut in range(0, len(whole), 97):
        path.write_bytes(whole[:cut])
        assert len(list(read_frames(path))) == int(np.sum(boundaries <= cut))


def test_a_corrupted_record_ends_the_readable_part(tmp_path: Path) -> None:
    records = [bytearray(encode_frame(_frame(i))) for i in range(3)]
    records[1][-10] ^= 0xFF  # flip bits in the second image
    path = tmp_path / "frames.ssf"
    path.write_bytes(b"".join(records))
    assert len(list(read_frames(path))) == 1
