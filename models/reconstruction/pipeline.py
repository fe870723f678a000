"""Frames → volume → coronal image, from a frames directory or from frames in memory, timed by stage."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from models.reconstruction.compounding import BoneEchoes, Compounder, CompoundingConfig, Volume, grid_for_poses
from models.reconstruction.coronal import CoronalConfig, CoronalImage, project_coronal
from models.reconstruction.errors import ReconstructionError
from models.reconstruction.frames import FrameBatch
from models.reconstruction.store import FramesReader
from models.ultrasound.geometry import ProbeGeometry


@dataclass(frozen=True)
class ReconstructionConfig:
    compounding: CompoundingConfig = field(default_factory=CompoundingConfig)
    coronal: CoronalConfig = field(default_factory=CoronalConfig)


@dataclass(frozen=True)
class Reconstruction:
    """The volume, the bone echoes, the coronal image, the frames' tracking data (no images) and stage timings [s]."""

    volume: Volume
    echoes: BoneEchoes
    coronal: CoronalImage
    tracking: FrameBatch
    geometry: ProbeGeometry
    seconds: dict[str, float]


def _run(
    tracking: FrameBatch,
    chunks: Callable[[], Iterable[FrameBatch]],
    geometry: ProbeGeometry,
    config: ReconstructionConfig,
    progress: Callable[[int], None] | None,
    seconds: dict[str, float],
) -> Reconstruction:
    if len(tracking) == 0:
        raise ReconstructionError("there are no frames to reconstruct")
    grid = grid_for_poses(tracking.T_patient_probe, geometry, config.compounding)
    t = time.perf_counter()
    compounder = Compounder(grid, geometry, config.compounding, tracking.T_patient_probe)
    for batch in chunks():
        compounder.add(batch)
        if progress is not None:
            progress(len(batch))
    seconds["compound"] = time.perf_counter() - t
    t = time.perf_counter()
    volume, echoes = compounder.finish()
    seconds["means_and_holes"] = time.perf_counter() - t
    t = time.perf_counter()
    coronal = project_coronal(volume, echoes, config.coronal)
    seconds["coronal"] = time.perf_counter() - t
    return Reconstruction(volume, echoes, coronal, tracking, geometry, seconds)


def reconstruct_frames(
    batch: FrameBatch,
    geometry: ProbeGeometry | None = None,
    config: ReconstructionConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> Reconstruction:
    """Reconstruct frames held in memory."""
    return _run(
        batch.without_images(),
        lambda: [batch],
        geometry or ProbeGeometry(),
        config or ReconstructionConfig(),
        progress,
        {},
    )


def reconstruct_directory(
    directory: Path, config: ReconstructionConfig | None = None, progress: Callable[[int], None] | None = None
) -> Reconstruction:
    """Reconstruct a ``sonospine.frames/1`` directory: poses first (cheap) to size the grid, then chunk by chunk."""
    t = time.perf_counter()
    reader = FramesReader(directory)
    tracking = reader.tracking()
    seconds = {"read_tracking": time.perf_counter() - t}
    return _run(tracking, reader.chunks, reader.header.geometry, config or ReconstructionConfig(), progress, seconds)
