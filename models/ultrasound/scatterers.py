"""The scatterer field of the physics model: complex scatterer amplitudes fixed in tissue coordinates.

Each voxel of a periodic grid in the patient frame (0.25 mm across, 0.5 mm along the spine, 0.125 mm in depth;
period 64 × 32 × 32 mm) holds one circular complex Gaussian amplitude: many sub-resolution scatterers of random
phase in a cell, so the beamformed echo is complex Gaussian and its envelope Rayleigh (fully developed speckle).
A coarse, smooth log-amplitude field (fat lobules, muscle septa; ≈ 1 × 2.5 × 0.4 mm correlation) multiplies it
where the tissue is not homogeneous (``structure_db``). Same pose → same scatterers, so frames are deterministic
and neighbouring frames share speckle, as the legacy texture does. Cached per seed (≈ 0.5 s to make).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

VOXEL_MM = (0.25, 0.5, 0.125)  # x, y, z of the patient frame
SHAPE_LOG2 = (8, 6, 8)  # 256 × 64 × 256 voxels
COARSE_VOXEL_MM = (0.5, 1.0, 0.25)
COARSE_SHAPE_LOG2 = (7, 5, 7)  # same period, 128 × 32 × 128


@dataclass(frozen=True)
class ScattererField:
    amplitude: np.ndarray  # flat complex64, E|a|² = 1
    structure: np.ndarray  # flat float32, zero-mean unit-std smooth field (scaled by structure_db at use)
    shape_log2: tuple[int, int, int]
    coarse_shape_log2: tuple[int, int, int]
    voxel_mm: tuple[float, float, float]
    coarse_voxel_mm: tuple[float, float, float]


@lru_cache(maxsize=2)
def scatterer_field(seed: int) -> ScattererField:
    """The field for ``seed`` (deterministic; cached)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CA7]))
    n = 1 << sum(SHAPE_LOG2)
    amp = np.empty(n, dtype=np.complex64)
    amp.real = rng.standard_normal(n, dtype=np.float32)
    amp.imag = rng.standard_normal(n, dtype=np.float32)
    amp *= np.float32(np.sqrt(0.5))
    coarse_shape = tuple(1 << k for k in COARSE_SHAPE_LOG2)
    sigma = (1.0 / COARSE_VOXEL_MM[0], 2.5 / COARSE_VOXEL_MM[1], 0.4 / COARSE_VOXEL_MM[2])
    coarse = ndimage.gaussian_filter(rng.standard_normal(coarse_shape, dtype=np.float32), sigma, mode="wrap")
    coarse = (coarse - coarse.mean()) / coarse.std()
    return ScattererField(
        amp, coarse.astype(np.float32).ravel(), SHAPE_LOG2, COARSE_SHAPE_LOG2, VOXEL_MM, COARSE_VOXEL_MM
    )
