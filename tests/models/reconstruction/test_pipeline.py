from pathlib import Path

import numpy as np

from models.reconstruction.frames import FrameBatch
from models.reconstruction.pipeline import reconstruct_directory, reconstruct_frames
from models.reconstruction.store import write_frames


def test_a_frames_directory_reconstructs_like_the_frames_in_memory(tmp_path: Path, partial_sweep: FrameBatch) -> None:
    part = partial_sweep.select(slice(0, 60))
    write_frames(tmp_path / "frames", part, chunk_max_frames=10, fsync=False)
    from_disk = reconstruct_directory(tmp_path / "frames")
    in_memory = reconstruct_frames(part)
    np.testing.assert_array_equal(from_disk.volume.data, in_memory.volume.data)
    np.testing.assert_array_equal(from_disk.coronal.pixels, in_memory.coronal.pixels)
    assert len(from_disk.tracking) == 60 and from_disk.tracking.images.size == 0
    assert {"read_tracking", "compound", "means_and_holes", "coronal"} <= set(from_disk.seconds)
