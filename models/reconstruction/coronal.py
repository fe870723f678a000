"""The coronal image: a projection of the volume inside a depth band that follows the spine's bony surface.

This is the volume projection imaging (VPI) of Scolioscan (Cheung et al., "Ultrasound volume projection imaging
for assessment of scoliosis", IEEE TMI 2015): the laminae, transverse processes and spinous processes lie at a
depth that changes along the spine (kyphosis, lordosis, the curve itself), so a flat slab cuts through them
obliquely. Here the band follows the bone surface:

1. the bone echoes found in every frame while compounding (bright echo above an acoustic shadow, see
   :func:`models.reconstruction.compounding.bone_echoes`) are binned on the coronal (x, y) grid, each with the
   weight of the sweep's local spacing (:func:`models.reconstruction.compounding.echo_weights`);
2. their depth z(x, y) is smoothed by normalised Gaussian convolution at three scales (3 mm where there is bone,
   15 mm and 60 mm to carry it over the gaps between bones, blended so the band has no seams);
3. each (x, y) column of the volume is projected over ``[z - band_below_mm, z + band_above_mm]`` (z posterior;
   ``max`` by default: bone surfaces are the brightest echoes; ``mean`` is the classic VPI average).

Over a narrow spinous process the band follows the laminae beneath it (the smoothing sees more lamina than tip),
so the spinous-process line appears as a dark shadow line, as in Scolioscan images.

Besides the image, the result keeps the **bone map** (echo density per mm², same grid), used by the curvature
measurement, and the band surface. Array orientation for analysis: row = +y (cranial) index, column = +x
(patient's right) index; :mod:`models.reconstruction.render` turns it for display.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from models.reconstruction.compounding import BoneEchoes, Volume


@dataclass(frozen=True)
class CoronalConfig:
    band_above_mm: float = 2.0  # towards the skin from the bone surface
    band_below_mm: float = 2.0  # into the body
    surface_smoothing_mm: float = 3.0
    projection: Literal["max", "mean"] = "max"

    def __post_init__(self) -> None:
        if self.band_above_mm < 0 or self.band_below_mm < 0 or self.band_above_mm + self.band_below_mm <= 0:
            raise ValueError(
                f"band_above_mm={self.band_above_mm}, band_below_mm={self.band_below_mm}: both must be >= 0 and the "
                "band must be thicker than 0"
            )
        if self.projection not in ("max", "mean"):
            raise ValueError(f"projection={self.projection!r}; allowed: 'max', 'mean'")


@dataclass(frozen=True)
class CoronalImage:
    """The projection on the (x, y) grid of the volume: ``pixels[iy, ix]`` at x = origin_x + ix · s,
    y = origin_y + iy · s [mm, frame P]."""

    pixels: np.ndarray  # (ny, nx) uint8, 0 outside the support
    support: np.ndarray  # (ny, nx) bool: the band held data
    bone: np.ndarray  # (ny, nx) float32 bone-echo density [echoes per mm² at the sweep's median spacing], smoothed
    surface_z_mm: np.ndarray  # (ny, nx) float32 band centre (bone surface) z in P
    origin_mm: tuple[float, float]  # (x, y) of pixel [0, 0]
    spacing_mm: float
    config: CoronalConfig

    @property
    def x_mm(self) -> np.ndarray:
        return self.origin_mm[0] + np.arange(self.pixels.shape[1]) * self.spacing_mm

    @property
    def y_mm(self) -> np.ndarray:
        return self.origin_mm[1] + np.arange(self.pixels.shape[0]) * self.spacing_mm

    def to_json(self) -> dict[str, object]:
        return {
            "pixel_spacing_mm": self.spacing_mm,
            "origin_mm": [round(self.origin_mm[0], 3), round(self.origin_mm[1], 3)],
            "shape_yx": list(self.pixels.shape),
            "projection": self.config.projection,
            "band_mm": [-self.config.band_below_mm, self.config.band_above_mm],
            "band": "follows the bone surface (bright echoes over acoustic shadow), smoothed at "
            f"{self.config.surface_smoothing_mm} mm",
        }


def _blur(values: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur; wide kernels run on a decimated copy (block sums), then are interpolated back (cheap)."""
    factor = int(sigma_px // 4)
    if factor < 2:
        return ndimage.gaussian_filter(values, sigma_px, mode="constant")
    ny, nx = values.shape
    py, px = -ny % factor, -nx % factor
    padded = np.pad(values, ((0, py), (0, px)))
    small = padded.reshape(padded.shape[0] // factor, factor, padded.shape[1] // factor, factor).sum(axis=(1, 3))
    small = ndimage.gaussian_filter(small, sigma_px / factor, mode="constant") / factor**2
    rows = (np.arange(ny) - (factor - 1) / 2.0) / factor
    cols = (np.arange(nx) - (factor - 1) / 2.0) / factor
    R, C = np.meshgrid(rows, cols, indexing="ij")
    return ndimage.map_coordinates(small, [R, C], order=1, mode="nearest")


def _normalised(values: np.ndarray, weights: np.ndarray, sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    return _blur(values, sigma_px), _blur(weights, sigma_px)


def bone_surface(volume: Volume, echoes: BoneEchoes, smoothing_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """(surface z [mm] (ny, nx), bone-echo density [1/mm²] (ny, nx)) on the volume's (x, y) grid; each echo counts
    with its ``weight`` (the sweep's local spacing, see :func:`models.reconstruction.compounding.echo_weights`)."""
    g = volume.grid
    ny, nx, _ = g.shape
    s = g.spacing_mm
    if len(echoes.points_mm) == 0:
        z_mid = g.origin_mm[2] + g.shape[2] * s / 2.0
        return np.full((ny, nx), z_mid, np.float32), np.zeros((ny, nx), np.float32)
    ix = np.clip(np.rint((echoes.points_mm[:, 0] - g.origin_mm[0]) / s).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.rint((echoes.points_mm[:, 1] - g.origin_mm[1]) / s).astype(np.int64), 0, ny - 1)
    cell = iy * nx + ix
    w_echo = np.ones(len(cell)) if echoes.weight is None else np.asarray(echoes.weight, dtype=np.float64)
    count = np.bincount(cell, weights=w_echo, minlength=ny * nx).reshape(ny, nx)
    zsum = np.bincount(cell, weights=w_echo * echoes.points_mm[:, 2], minlength=ny * nx).reshape(ny, nx)
    z_num, w = np.zeros((ny, nx)), np.zeros((ny, nx))
    for sigma_mm, blend in ((smoothing_mm, 1.0), (15.0, 1e-2), (60.0, 1e-4)):
        zs, ws = _normalised(zsum, count, sigma_mm / s)
        z_num += blend * zs
        w += blend * ws
    fallback = float(np.median(echoes.points_mm[:, 2]))
    surface = np.where(w > 1e-12, z_num / np.maximum(w, 1e-300), fallback)
    density = ndimage.gaussian_filter(count, 1.0 / s) / (s * s)
    return surface.astype(np.float32), density.astype(np.float32)


def project_coronal(volume: Volume, echoes: BoneEchoes, config: CoronalConfig | None = None) -> CoronalImage:
    """Project ``volume`` in the band around the bone surface (see the module docstring)."""
    cfg = config or CoronalConfig()
    g = volume.grid
    s = g.spacing_mm
    surface, density = bone_surface(volume, echoes, cfg.surface_smoothing_mm)
    centre = np.rint((surface - g.origin_mm[2]) / s).astype(np.int64)
    offsets = np.arange(-round(cfg.band_below_mm / s), round(cfg.band_above_mm / s) + 1)
    index = np.clip(centre[:, :, None] + offsets[None, None, :], 0, g.shape[2] - 1)
    band = np.take_along_axis(volume.data, index, axis=2)
    known = np.take_along_axis(volume.known, index, axis=2)
    support = np.asarray(known.any(axis=2), dtype=bool)
    if cfg.projection == "max":
        pixels = np.where(known, band, 0).max(axis=2)
    else:
        total = np.where(known, band, 0).sum(axis=2, dtype=np.float32)
        pixels = np.rint(total / np.maximum(known.sum(axis=2), 1)).astype(np.uint8)
    return CoronalImage(
        pixels=pixels.astype(np.uint8),
        support=support,
        bone=density,
        surface_z_mm=surface,
        origin_mm=(float(g.origin_mm[0]), float(g.origin_mm[1])),
        spacing_mm=s,
        config=cfg,
    )
