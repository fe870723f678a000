"""Speckle: a log-envelope texture fixed in tissue coordinates, so the same pose gives the same image and
neighbouring frames share their speckle.

Fully developed speckle is the envelope of a complex Gaussian field blurred by the point-spread function;
here that field is made once per seed on a periodic grid (0.125 mm across and in depth, 0.5 mm along the
spine; period 64 × 32 × 32 mm), blurred anisotropically (axial < lateral < elevation, like a 7.5 MHz linear
probe), and stored as 20·log10(envelope) with a coarser tissue texture (fat lobules, muscle septa) added.
Values are float32 dB around 0 (std ≈ 6 dB). The grid is cached per process: it takes a few seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

VOXEL_MM = (0.125, 0.5, 0.125)  # x, y, z of the patient frame
SHAPE_LOG2 = (9, 6, 8)  # 512 × 64 × 256 voxels


@dataclass(frozen=True)
class SpeckleTexture:
    db: np.ndarray  # flat (nx·ny·nz,) float32
    shape_log2: tuple[int, int, int]
    voxel_mm: tuple[float, float, float]

    def lookup(self, ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
        """Texture [dB] at integer voxel indices (any ints; wrapped periodically)."""
        lx, ly, lz = self.shape_log2
        flat = ((ix & ((1 << lx) - 1)) << (ly + lz)) | ((iy & ((1 << ly) - 1)) << lz) | (iz & ((1 << lz) - 1))
        return self.db[flat]


@lru_cache(maxsize=2)
def speckle_texture(seed: int) -> SpeckleTexture:
    """The texture for ``seed`` (deterministic; cached)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5BEC]))
    shape = tuple(1 << k for k in SHAPE_LOG2)
    sigma_fine = (0.45 / VOXEL_MM[0], 0.8 / VOXEL_MM[1], 0.15 / VOXEL_MM[2])
    re = ndimage.gaussian_filter(rng.standard_normal(shape, dtype=np.float32), sigma_fine, mode="wrap")
    im = ndimage.gaussian_filter(rng.standard_normal(shape, dtype=np.float32), sigma_fine, mode="wrap")
    power = re * re + im * im
    db = 10.0 * np.log10(power / power.mean() + 1e-6)
    del re, im, power
    sigma_coarse = (1.0 / VOXEL_MM[0], 2.5 / VOXEL_MM[1], 0.4 / VOXEL_MM[2])
    coarse = ndimage.gaussian_filter(rng.standard_normal(shape, dtype=np.float32), sigma_coarse, mode="wrap")
    db += coarse * (3.0 / coarse.std())
    np.clip(db, -30.0, 15.0, out=db)
    return SpeckleTexture(db.astype(np.float32).ravel(), SHAPE_LOG2, VOXEL_MM)
