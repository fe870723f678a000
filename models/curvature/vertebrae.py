"""Vertebrae in the coronal image: where their posterior arches are, and how much each one is tilted.

**Bone map.** The coronal projection keeps, per pixel, the density of bone echoes (bright echo over acoustic
shadow) seen there; normalised to [0, 1] it is a clean silhouette of the posterior elements: laminae, facet
columns, transverse processes, spinous processes.

**Arches.** Along the spine's centre line, the bone in a lateral band on both sides (6–20 mm out: laminae and
facets, clear of the spinous process) rises at every posterior arch and falls in the gaps between them; its peaks
are the arches.

**Tilt by symmetry.** A vertebra is mirror-symmetric about its own cranio-caudal axis, and that axis is tilted in
the coronal plane by exactly the vertebra's endplate tilt (the quantity a Cobb angle is made of). So the tilt of a
vertebra is the angle of the line about which its patch of the bone map best mirrors onto itself: for candidate
angles θ and axis offsets the left and right halves of a window (±40 mm across, ±12 mm along the axis) are
compared by normalised cross-correlation, coarse to fine. Axial rotation breaks the symmetry a little, but it is
smallest at the end vertebrae of a curve, the ones the Cobb angle uses. Pixels outside the imaged region are left
out of the comparison (the image is ±40 mm wide around the probe path, not around the vertebra).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal

from models.reconstruction.coronal import CoronalImage


@dataclass(frozen=True)
class VertebraConfig:
    sample_mm: float = 1.0  # grid the bone map is compared on
    centre_window_mm: float = 45.0  # bone within this of the spinous line sets the centre line
    arch_band_mm: tuple[float, float] = (6.0, 20.0)  # lateral band whose bone marks the arches
    arch_min_spacing_mm: float = 12.0
    arch_prominence: float = 0.08  # of the band's bone fraction (0–1)
    half_width_mm: float = 40.0  # symmetry window, across the axis
    half_height_mm: float = 12.0  # ... and along it
    max_tilt_deg: float = 45.0
    search_deg: float = 15.0  # tilts searched around the spine's local direction
    max_offset_mm: float = 8.0  # axis search across the first guess
    inner_mm: float = 2.0  # the window's halves start this far from the axis


REFERENCE_PITCH_MM = 24.0  # the level pitch the lengths above are set for (mid-spine of an average adult)


def scaled_to_pitch(config: VertebraConfig, pitch_mm: float) -> VertebraConfig:
    """The arch band, the arches' spacing and the window's height scaled with the spine's measured level pitch
    (a tall patient's vertebrae are larger); the window's width stays: the image is 80 mm wide whatever the
    patient."""
    k = float(np.clip(pitch_mm / REFERENCE_PITCH_MM, 0.75, 1.5))
    return VertebraConfig(
        **{
            **config.__dict__,
            "arch_band_mm": (config.arch_band_mm[0] * k, config.arch_band_mm[1] * k),
            "arch_min_spacing_mm": config.arch_min_spacing_mm * k,
            "half_height_mm": config.half_height_mm * k,
        }
    )


@dataclass(frozen=True)
class BoneMap:
    """The bone silhouette on a ``sample_mm`` grid: ``value[iy, ix]`` in [0, 1] at (x0 + ix·s, y0 + iy·s)."""

    value: np.ndarray
    support: np.ndarray  # float 0/1: inside the imaged region
    origin_mm: tuple[float, float]
    spacing_mm: float

    def sample(self, x_mm: np.ndarray, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(bone, support) at points (bilinear; outside the grid: 0, 0)."""
        coords = [(y_mm - self.origin_mm[1]) / self.spacing_mm, (x_mm - self.origin_mm[0]) / self.spacing_mm]
        bone = ndimage.map_coordinates(self.value, coords, order=1, cval=0.0)
        inside = ndimage.map_coordinates(self.support, coords, order=1, cval=0.0)
        return bone, inside

    @property
    def y_mm(self) -> np.ndarray:
        return self.origin_mm[1] + np.arange(self.value.shape[0]) * self.spacing_mm

    @property
    def x_mm(self) -> np.ndarray:
        return self.origin_mm[0] + np.arange(self.value.shape[1]) * self.spacing_mm


@dataclass(frozen=True)
class VertebraTilt:
    """One vertebra's axis: centre (x, y) [mm], tilt [deg] (+ = right end of the endplate cranial), symmetry score
    (NCC, 1 = perfect mirror), and what placed it ('arch' from the bone map, 'tip' from a spinous-process tip)."""

    x_mm: float
    y_mm: float
    tilt_deg: float
    score: float
    source: str


def bone_map(coronal: CoronalImage, config: VertebraConfig) -> BoneMap:
    """Normalised bone-echo density resampled to ``config.sample_mm`` (block means)."""
    factor = max(1, round(config.sample_mm / coronal.spacing_mm))
    density = coronal.bone.astype(np.float64)
    positive = density[density > 0]
    scale = float(np.percentile(positive, 95)) if positive.size else 1.0
    value = np.clip(density / max(scale, 1e-9), 0.0, 1.0)
    support = coronal.support.astype(np.float64)
    ny, nx = value.shape[0] // factor, value.shape[1] // factor
    value = value[: ny * factor, : nx * factor].reshape(ny, factor, nx, factor).mean(axis=(1, 3))
    support = support[: ny * factor, : nx * factor].reshape(ny, factor, nx, factor).mean(axis=(1, 3))
    s = coronal.spacing_mm
    origin = (coronal.origin_mm[0] + (factor - 1) * s / 2.0, coronal.origin_mm[1] + (factor - 1) * s / 2.0)
    return BoneMap(value, support, origin, s * factor)


def centre_line(bones: BoneMap, x_guess: np.ndarray, config: VertebraConfig) -> np.ndarray:
    """Per bone-map row, the x [mm] of the bone's centre of mass within ``centre_window_mm`` of ``x_guess`` (the
    spinous line at that row), smoothed along y; rows without bone keep the guess."""
    x = bones.x_mm[None, :]
    near = np.abs(x - x_guess[:, None]) <= config.centre_window_mm
    w = bones.value * near
    mass = w.sum(axis=1)
    centroid = np.where(mass > 0, (w * x).sum(axis=1) / np.maximum(mass, 1e-9), x_guess)
    sigma = 10.0 / bones.spacing_mm
    weight = ndimage.gaussian_filter1d(mass, sigma)
    smooth = ndimage.gaussian_filter1d(centroid * mass, sigma) / np.maximum(weight, 1e-9)
    return np.where(weight > 1e-6, smooth, x_guess)


def direction_tilt_deg(y_mm: np.ndarray, x_mm: np.ndarray) -> np.ndarray:
    """Tilt [deg] of the normal to a line x(y) (the axis of a vertebra on it is along the line)."""
    return np.degrees(np.arctan2(-np.gradient(x_mm, y_mm), 1.0))


@dataclass(frozen=True)
class LaminaDepth:
    """Per bone-map row (``y_mm``): the depth ``z_mm`` [mm, P] of the bone surface in the lateral band (laminae,
    facets), interpolated across rows without bone there; ``seen`` marks the rows where bone was there."""

    y_mm: np.ndarray
    z_mm: np.ndarray
    seen: np.ndarray

    def around(self, y_mm: float, within_mm: float) -> float | None:
        """The median depth of the rows within ``within_mm`` of ``y_mm`` where bone was seen (None: none seen).
        The median: a row's reading can catch a process or a transverse process in the band."""
        near = self.seen & (np.abs(self.y_mm - y_mm) <= within_mm)
        return float(np.median(self.z_mm[near])) if near.any() else None


def lamina_depth(coronal: CoronalImage, bones: BoneMap, x_centre: np.ndarray, config: VertebraConfig) -> LaminaDepth:
    """The laminae's depth along the spine, from the coronal image's band surface (see :class:`LaminaDepth`)."""
    y = coronal.y_mm
    xc = np.interp(y, bones.y_mm, x_centre)
    u = np.abs(coronal.x_mm[None, :] - xc[:, None])
    band = (u >= config.arch_band_mm[0]) & (u <= config.arch_band_mm[1]) & coronal.support
    density = coronal.bone
    positive = density[density > 0]
    bony = band & (density > (0.3 * float(np.percentile(positive, 95)) if positive.size else np.inf))
    z = np.where(bony, coronal.surface_z_mm, np.nan)
    have = bony.any(axis=1)
    seen = np.interp(bones.y_mm, y, have.astype(float)) > 0.5
    rows = np.full(len(y), np.nan)
    rows[have] = np.nanmedian(z[have], axis=1)
    if not have.any():
        return LaminaDepth(bones.y_mm, np.interp(bones.y_mm, y, np.nanmedian(coronal.surface_z_mm, axis=1)), seen)
    filled = np.interp(y, y[have], rows[have])
    return LaminaDepth(bones.y_mm, np.interp(bones.y_mm, y, filled), seen)


def find_arches(bones: BoneMap, x_centre: np.ndarray, config: VertebraConfig) -> np.ndarray:
    """y [mm] of the posterior arches (peaks of the bone in the lateral band), caudal to cranial."""
    u = np.abs(bones.x_mm[None, :] - x_centre[:, None])
    band = (u >= config.arch_band_mm[0]) & (u <= config.arch_band_mm[1])
    seen = (bones.support > 0.5) & band
    fraction = (bones.value * seen).sum(axis=1) / np.maximum(seen.sum(axis=1), 1)
    profile = ndimage.gaussian_filter1d(fraction, 2.0 / bones.spacing_mm)
    peaks, _ = signal.find_peaks(
        profile,
        distance=max(1, round(config.arch_min_spacing_mm / bones.spacing_mm)),
        prominence=config.arch_prominence,
    )
    return bones.y_mm[peaks]


class SymmetryTilt:
    """Mirror-symmetry search of the vertebral axis around a first guess (see the module docstring): a coarse
    search on a 2 mm pattern within ``search_deg`` of the guessed tilt, then a fine one on the 1 mm pattern."""

    def __init__(self, bones: BoneMap, config: VertebraConfig) -> None:
        self.bones, self.config = bones, config
        self._coarse = self._pattern(2.0)
        self._fine = self._pattern(max(bones.spacing_mm, 1.0))

    def _pattern(self, step: float) -> tuple[np.ndarray, np.ndarray]:
        u = np.arange(self.config.inner_mm, self.config.half_width_mm + 1e-9, step)
        v = np.arange(-self.config.half_height_mm, self.config.half_height_mm + 1e-9, step)
        U, V = np.meshgrid(u, v)
        return U.ravel(), V.ravel()

    def _scores(
        self,
        x0: float,
        y0: float,
        tilts_deg: np.ndarray,
        offsets_mm: np.ndarray,
        pattern: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """(len(tilts), len(offsets)) NCC of the window's halves mirrored about each candidate axis."""
        a = np.radians(tilts_deg)[:, None, None]
        o = offsets_mm[None, :, None]
        ca, sa = np.cos(a), np.sin(a)
        cx, cy = x0 + o * ca, y0 + o * sa  # axis centre moved across the axis
        u, v = pattern[0][None, None, :], pattern[1][None, None, :]
        xl, yl = cx - u * ca - v * sa, cy - u * sa + v * ca
        xr, yr = cx + u * ca - v * sa, cy + u * sa + v * ca
        left, in_l = self.bones.sample(xl, yl)
        right, in_r = self.bones.sample(xr, yr)
        w = (in_l > 0.5) & (in_r > 0.5)
        count = w.sum(axis=2)
        n = np.maximum(count, 1)
        ml = (left * w).sum(axis=2) / n
        mr = (right * w).sum(axis=2) / n
        dl = (left - ml[..., None]) * w
        dr = (right - mr[..., None]) * w
        num = (dl * dr).sum(axis=2)
        den = np.sqrt((dl * dl).sum(axis=2) * (dr * dr).sum(axis=2))
        score = np.where(den > 1e-9, num / np.maximum(den, 1e-12), -1.0)
        return np.where(count >= 0.25 * pattern[0].size, score, -1.0)

    def measure(self, x0: float, y0: float, guess_deg: float, source: str) -> VertebraTilt:
        """The axis near (x0, y0) [mm] whose tilt is within ``search_deg`` of ``guess_deg``."""
        cfg = self.config
        lo = max(guess_deg - cfg.search_deg, -cfg.max_tilt_deg)
        hi = min(guess_deg + cfg.search_deg, cfg.max_tilt_deg)
        tilts = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / 1.5)) + 1))
        offsets = np.arange(-cfg.max_offset_mm, cfg.max_offset_mm + 1e-9, 2.0)
        s = self._scores(x0, y0, tilts, offsets, self._coarse)
        i, j = np.unravel_index(int(np.argmax(s)), s.shape)
        fine_t = tilts[i] + np.arange(-1.5, 1.5 + 1e-9, 0.25)
        fine_o = offsets[j] + np.arange(-1.0, 1.0 + 1e-9, 0.5)
        s = self._scores(x0, y0, fine_t, fine_o, self._fine)
        i, j = np.unravel_index(int(np.argmax(s)), s.shape)
        tilt = float(fine_t[i])
        if 0 < i < len(fine_t) - 1:  # vertex of the parabola through the best three
            a, b, c = s[i - 1, j], s[i, j], s[i + 1, j]
            curvature = a - 2 * b + c
            if curvature < 0:
                tilt += 0.25 * 0.5 * (a - c) / curvature
        a_rad = np.radians(tilt)
        offset = float(fine_o[j])
        return VertebraTilt(x0 + offset * np.cos(a_rad), y0 + offset * np.sin(a_rad), tilt, float(s[i, j]), source)
