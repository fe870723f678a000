import json
from pathlib import Path

import numpy as np
import pytest

from models.reconstruction.errors import FrameError, FramesFormatError
from models.reconstruction.frames import FrameBatch, FrameDetection, TrackedFrame
from models.reconstruction.store import FRAMES_SCHEMA, FramesReader, FramesWriter
from tests.models.reconstruction.conftest import frame, identity_pose


def _frames(n: int, rng: np.random.Generator) -> list[TrackedFrame]:
    out = []
    for i in range(n):
        image = rng.integers(0, 256, (480, 640), dtype=np.uint8)
        det = None if i % 3 == 0 else FrameDetection(i % 2 == 0, 0.9, 320.0 + i, 150.0, 0.125 * (0.5 + i))
        out.append(frame(image, identity_pose(y_mm=i * 0.3), time_s=i * 0.1, detection=det))
    return out


def test_round_trip_keeps_every_column(tmp_path: Path) -> None:
    frames = _frames(23, np.random.default_rng(0))
    with FramesWriter(tmp_path / "f", chunk_max_frames=10, meta={"scan": 7}) as writer:
        for f in frames:
            writer.append(f)
    reader = FramesReader(tmp_path / "f")
    assert len(reader) == 3  # 10 + 10 + 3
    assert reader.header.complete and reader.header.frames == 23 and reader.header.meta == {"scan": 7}
    back = reader.read()
    assert len(back) == 23
    for original, restored in zip(frames, back, strict=True):
        np.testing.assert_array_equal(original.image, restored.image)
        np.testing.assert_allclose(original.T_patient_probe, restored.T_patient_probe)
        assert restored.time_s == pytest.approx(original.time_s)
        if original.detection is None:
            assert restored.detection is None
        else:
            assert restored.detection is not None and restored.detection.present == original.detection.present
            assert restored.detection.lateral_offset_mm == pytest.approx(original.detection.lateral_offset_mm, abs=1e-5)
    tracking = reader.tracking()
    assert tracking.images.shape == (23, 0, 0)
    np.testing.assert_array_equal(tracking.det_ran, [f.detection is not None for f in frames])


def test_a_chunk_is_closed_after_a_second_even_when_frames_are_few(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    with FramesWriter(tmp_path / "f", chunk_max_frames=100, chunk_max_age_s=1.0, fsync=False) as writer:
        for i in range(25):  # 2.4 s at 10 frames/s
            writer.append(frame(rng.integers(0, 256, (480, 640), dtype=np.uint8), identity_pose(), time_s=0.1 * i))
            if i == 10:  # frames 0..10 span 1.0 s: written, before the writer is closed
                assert len(list((tmp_path / "f").glob("chunk-*.npz"))) == 1
    sizes = [len(c) for c in FramesReader(tmp_path / "f").chunks(images=False)]
    assert sizes == [11, 11, 3]  # each closed when its newest frame is 1.0 s after its first


def test_a_crash_leaves_every_written_chunk_readable(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    writer = FramesWriter(tmp_path / "f", chunk_max_frames=5, fsync=False)
    for f in _frames(12, rng):
        writer.append(f)
    # the process dies here: no close(); a half-written temporary is left behind
    (tmp_path / "f" / ".chunk-000002.npz.tmp").write_bytes(b"PK\x03\x04 torn")
    reader = FramesReader(tmp_path / "f")
    assert not reader.header.complete and reader.header.frames is None
    assert len(reader.read()) == 10  # the last 2 frames (< 1 s) were only buffered


def test_background_writer_writes_the_same_files(tmp_path: Path) -> None:
    frames = _frames(17, np.random.default_rng(3))
    with FramesWriter(tmp_path / "f", chunk_max_frames=4, background=True, fsync=False) as writer:
        for f in frames:
            writer.append(f)
    back = FramesReader(tmp_path / "f").read()
    np.testing.assert_array_equal(back.images, np.stack([f.image for f in frames]))


def test_bad_frames_are_refused_naming_the_field(tmp_path: Path) -> None:
    writer = FramesWriter(tmp_path / "f", fsync=False)
    with pytest.raises(FrameError, match=r"'image'.*uint8.*480, 640"):
        writer.append(frame(np.zeros((480, 640), np.float32), identity_pose()))
    with pytest.raises(FrameError, match="'image'"):
        writer.append(frame(np.zeros((240, 320), np.uint8), identity_pose()))
    sheared = identity_pose()
    sheared[0, 1] = 0.3
    with pytest.raises(FrameError, match="rotation"):
        writer.append(frame(np.zeros((480, 640), np.uint8), sheared))
    in_mm = identity_pose()
    in_mm[:3, 3] = [10.0, 250.0, 40.0]  # millimetres by mistake
    with pytest.raises(FrameError, match="not in metres"):
        writer.append(frame(np.zeros((480, 640), np.uint8), in_mm))


def test_a_directory_is_written_once(tmp_path: Path) -> None:
    FramesWriter(tmp_path / "f", fsync=False).close()
    with pytest.raises(FramesFormatError, match="already holds frames"):
        FramesWriter(tmp_path / "f", fsync=False)


def test_reader_refuses_other_schemas_missing_chunks_and_bad_arrays(tmp_path: Path) -> None:
    with pytest.raises(FramesFormatError, match=r"frames\.json is missing"):
        FramesReader(tmp_path)
    directory = tmp_path / "f"
    with FramesWriter(directory, chunk_max_frames=2, fsync=False) as writer:
        for f in _frames(6, np.random.default_rng(4)):
            writer.append(f)
    header = json.loads((directory / "frames.json").read_text())
    (directory / "chunk-000001.npz").unlink()
    with pytest.raises(FramesFormatError, match="chunk 000001 is missing"):
        FramesReader(directory)
    (directory / "frames.json").write_text(json.dumps({**header, "schema": "sonospine.frames/0"}))
    with pytest.raises(FramesFormatError, match=f"allowed: '{FRAMES_SCHEMA}'"):
        FramesReader(directory)


def test_frame_batch_iterates_back_into_records() -> None:
    frames = _frames(4, np.random.default_rng(5))
    batch = FrameBatch.from_frames(frames)
    for original, restored in zip(frames, batch, strict=True):
        if original.detection is None:
            assert restored.detection is None
            continue
        assert restored.detection is not None and restored.detection.present == original.detection.present
        assert restored.detection.x_px == pytest.approx(original.detection.x_px)  # stored as float32
        assert restored.detection.confidence == pytest.approx(original.detection.confidence, abs=1e-6)
    assert len(batch.select(batch.det_ran)) == 2
