"""Tracked frames → voxel volume → coronal image.

- :mod:`~models.reconstruction.frames` — ``TrackedFrame`` (what the scan worker records per frame) and
  ``FrameBatch`` (the same, column-wise);
- :mod:`~models.reconstruction.store` — the frames directory (``sonospine.frames/1``): ``FramesWriter`` appends
  during the scan (crash loses at most the last second), ``FramesReader`` reads it back;
- :mod:`~models.reconstruction.compounding` — pixel-nearest-neighbour compounding with mean and hole filling;
- :mod:`~models.reconstruction.coronal` — projection in a depth band that follows the bone surface;
- :mod:`~models.reconstruction.render` — the PNG with scale bar and orientation marks;
- :mod:`~models.reconstruction.pipeline` — all of it, timed; :mod:`~models.reconstruction.simulate` — a simulated
  tracked sweep over a phantom (tests, benchmark, docs).

Use::

    with FramesWriter(scan_dir / "frames") as writer:        # worker side, during the scan
        writer.append(TrackedFrame(image, T_patient_probe, time_s, force_n, FrameDetection.of(detection)))
    rec = reconstruct_directory(scan_dir / "frames")           # after it: rec.volume, rec.coronal, rec.seconds
"""

from models.reconstruction.compounding import BoneEchoes, CompoundingConfig, Volume, VolumeGrid
from models.reconstruction.coronal import CoronalConfig, CoronalImage, project_coronal
from models.reconstruction.errors import FrameError, FramesFormatError, ReconstructionError
from models.reconstruction.frames import FrameBatch, FrameDetection, TrackedFrame
from models.reconstruction.pipeline import (
    Reconstruction,
    ReconstructionConfig,
    reconstruct_directory,
    reconstruct_frames,
)
from models.reconstruction.render import RenderConfig, RenderedImage, render_coronal
from models.reconstruction.store import FRAMES_SCHEMA, FramesReader, FramesWriter, write_frames

__all__ = [
    "FRAMES_SCHEMA",
    "BoneEchoes",
    "CompoundingConfig",
    "CoronalConfig",
    "CoronalImage",
    "FrameBatch",
    "FrameDetection",
    "FrameError",
    "FramesFormatError",
    "FramesReader",
    "FramesWriter",
    "Reconstruction",
    "ReconstructionConfig",
    "ReconstructionError",
    "RenderConfig",
    "RenderedImage",
    "TrackedFrame",
    "Volume",
    "VolumeGrid",
    "project_coronal",
    "reconstruct_directory",
    "reconstruct_frames",
    "render_coronal",
    "write_frames",
]
