"""Pixel-nearest-neighbour (PNN) compounding of tracked frames into a voxel volume, with hole filling.

Method (Rohling et al., "A comparison of freehand three-dimensional ultrasound reconstruction techniques",
Med. Image Anal. 1999, §2.1 "pixel nearest neighbour"): every pixel is put into the voxel nearest to its position
in the patient frame P; a voxel's value is the mean of the pixels it received (mean compounding); empty voxels
that lie between filled ones are then filled from their filled face-neighbours (hole filling).

Choices made for speed (a full T1–L5 scan is ~1,700 frames of 480 × 640 = 0.5 G pixels, 5 s budget on 2 cores):

- The image is first averaged over blocks of ``b × b`` pixels, ``b = round(spacing / pixel)`` (4 × 4 = 0.5 mm for
  the default 0.125 mm pixels and 0.5 mm voxels), and each block goes to its nearest voxel. At the voxel pitch the
  16 pixels of a block would mostly land in the same voxel anyway; averaging them first gives the same mean
  compounding with 16× fewer scattered samples (the in-plane positions differ by at most half a voxel).
- Pixel positions are affine in (row, col), so each frame's voxel coordinates are two broadcast outer sums per
  axis; the scatter is one ``np.bincount`` per chunk of frames over the slab of voxels the chunk touches, with the
  sample count packed into the same float64 sum (value + 2³²), so sums and counts come from one pass.
- The volume is axis-aligned in P, stored ``(ny, nx, nz)`` (z fastest), uint8; ``known`` marks voxels that hold
  data (received pixels or were filled).

The same pass also finds **bone echoes** in every frame (:func:`bone_echoes`): a bright echo with acoustic shadow
from it to the bottom of the image. The coronal projection uses them to place its depth band.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.reconstruction.errors import ReconstructionConfigError, ReconstructionError
from models.reconstruction.frames import FrameBatch
from models.ultrasound.geometry import ProbeGeometry

_PACK = float(2**32)  # count is packed above the sum: total = sum + count · 2^32 (exact in float64)


@dataclass(frozen=True)
class CompoundingConfig:
    """Settings of the compounding; lengths in mm."""

    spacing_mm: float = 0.5  # voxel edge
    chunk_frames: int = 64  # frames scattered per bincount (memory vs. overhead)
    max_gap_mm: float = 1.5  # holes up to this wide (between frames, along any axis) are filled
    max_voxels: int = 400_000_000  # refuse volumes larger than this (a wrong pose in metres vs mm, ...)
    # bone echoes (grey levels of the 0–255 image, after block averaging)
    shadow_level: float = 40.0  # below this a block counts as shadow
    echo_level: float = 150.0  # a bone echo is at least this bright
    min_shadow_mm: float = 3.0  # shadow must run at least this far, down to the bottom of the image
    echo_search_mm: float = 2.5  # the echo is looked for this far above where the shadow starts

    def __post_init__(self) -> None:
        if not 0.05 <= self.spacing_mm <= 5.0:
            raise ReconstructionConfigError(f"spacing_mm={self.spacing_mm}; allowed 0.05–5 mm")
        if self.chunk_frames < 1 or self.max_gap_mm < 0:
            raise ReconstructionConfigError(
                f"chunk_frames={self.chunk_frames} must be >= 1, max_gap_mm={self.max_gap_mm} >= 0"
            )


@dataclass(frozen=True)
class VolumeGrid:
    """Voxel (iy, ix, iz) has its centre at ``origin_mm + (ix, iy, iz) · spacing_mm`` in P (x, y, z)."""

    origin_mm: np.ndarray  # (3,) x, y, z of voxel (0, 0, 0)
    spacing_mm: float
    shape: tuple[int, int, int]  # (ny, nx, nz)

    @property
    def voxels(self) -> int:
        return int(np.prod(self.shape))

    def to_json(self) -> dict[str, object]:
        return {
            "origin_mm": [round(float(v), 4) for v in self.origin_mm],
            "spacing_mm": self.spacing_mm,
            "shape_yxz": list(self.shape),
        }


@dataclass(frozen=True)
class Volume:
    """The compounded volume: ``data`` (ny, nx, nz) uint8 grey levels, ``known`` (ny, nx, nz) bool."""

    data: np.ndarray
    known: np.ndarray
    grid: VolumeGrid
    filled_voxels: int  # voxels that received pixels
    hole_filled_voxels: int  # voxels filled from neighbours

    def save(self, path: Path) -> Path:
        """Write the volume as an .npz (``data``, ``known``, ``origin_mm``, ``spacing_mm``; axes y, x, z)."""
        np.savez_compressed(
            path, data=self.data, known=self.known, origin_mm=self.grid.origin_mm, spacing_mm=self.grid.spacing_mm
        )
        return Path(path)


@dataclass(frozen=True)
class BoneEchoes:
    """Bone surface points seen in the frames: ``points_mm`` (M, 3) in P, ``level`` (M,) echo grey level,
    ``frame`` (M,) index of the frame, ``depth_mm`` (M,) depth in the image, ``weight`` (M,) the sweep's local
    spacing at the echo over its median (:func:`echo_weights`; None: not known, 1 each)."""

    points_mm: np.ndarray
    level: np.ndarray
    frame: np.ndarray
    depth_mm: np.ndarray
    weight: np.ndarray | None = None

    @classmethod
    def concatenate(cls, parts: list[BoneEchoes]) -> BoneEchoes:
        if not parts:
            return cls(np.zeros((0, 3)), np.zeros(0, np.float32), np.zeros(0, np.int64), np.zeros(0, np.float32))
        return cls(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("points_mm", "level", "frame", "depth_mm"))
        )


@dataclass(frozen=True)
class _BlockLayout:
    b: int  # block edge [pixels]
    rows: int
    cols: int
    x_mm: np.ndarray  # (cols,) probe x of block centres
    z_mm: np.ndarray  # (rows,) probe z (depth) of block centres


def _layout(geometry: ProbeGeometry, spacing_mm: float) -> _BlockLayout:
    b = max(1, round(spacing_mm / geometry.pixel_mm))
    rows, cols = geometry.height_px // b, geometry.width_px // b
    col_c = np.arange(cols) * b + (b - 1) / 2.0
    row_c = np.arange(rows) * b + (b - 1) / 2.0
    return _BlockLayout(b, rows, cols, geometry.lateral_mm(col_c), geometry.depth_of_row_mm(row_c))


def block_sums(images: np.ndarray, b: int) -> np.ndarray:
    """(n, H // b, W // b) uint16 sums of ``b × b`` pixel blocks of (n, H, W) uint8 images (b ≤ 16)."""
    if b == 1:
        return images.astype(np.uint16)
    _, H, W = images.shape
    images = images[:, : H - H % b, : W - W % b]
    rows = images[:, 0::b].astype(np.uint16)
    for i in range(1, b):
        rows += images[:, i::b]
    out = rows[:, :, 0::b].copy()
    for i in range(1, b):
        out += rows[:, :, i::b]
    return out


def grid_for_poses(T_patient_probe: np.ndarray, geometry: ProbeGeometry, config: CompoundingConfig) -> VolumeGrid:
    """The smallest axis-aligned grid (plus one voxel) holding every pixel of frames at these poses (N, 4, 4) [m]."""
    if len(T_patient_probe) == 0:
        raise ReconstructionError("no frames to compound")
    half = geometry.aperture_mm / 2.0
    corners = np.array(
        [[-half, 0.0, 0.0], [half, 0.0, 0.0], [-half, 0.0, geometry.depth_mm], [half, 0.0, geometry.depth_mm]]
    )
    R, t = T_patient_probe[:, :3, :3], T_patient_probe[:, :3, 3] * 1000.0
    points = np.einsum("nij,kj->nki", R, corners).reshape(-1, 3) + np.repeat(t, 4, axis=0)
    s = config.spacing_mm
    lo = np.floor(points.min(axis=0) / s) * s - s
    hi = np.ceil(points.max(axis=0) / s) * s + s
    nx, ny, nz = (np.round((hi - lo) / s).astype(int) + 1).tolist()
    grid = VolumeGrid(lo, s, (ny, nx, nz))
    if grid.voxels > config.max_voxels:
        raise ReconstructionError(
            f"the frames span {np.round(hi - lo).tolist()} mm, i.e. {grid.voxels:,} voxels at {s} mm; at most "
            f"{config.max_voxels:,} are allowed (are the poses in metres?)"
        )
    return grid


def frame_slab_ranges(T_patient_probe: np.ndarray, geometry: ProbeGeometry, grid: VolumeGrid) -> np.ndarray:
    """(N, 2) first and last y-slab (inclusive, ±1 for rounding) each frame's pixels can land in."""
    half = geometry.aperture_mm / 2.0
    corners = np.array(
        [[-half, 0.0, 0.0], [half, 0.0, 0.0], [-half, 0.0, geometry.depth_mm], [half, 0.0, geometry.depth_mm]]
    )
    y = np.einsum("nj,kj->nk", T_patient_probe[:, 1, :3], corners) + T_patient_probe[:, 1, 3:4] * 1000.0
    slabs = (y - grid.origin_mm[1]) / grid.spacing_mm
    lo = np.clip(np.floor(slabs.min(axis=1)).astype(np.int64) - 1, 0, grid.shape[0] - 1)
    hi = np.clip(np.ceil(slabs.max(axis=1)).astype(np.int64) + 1, 0, grid.shape[0] - 1)
    return np.stack([lo, hi], axis=1)


class Compounder:
    """Accumulates chunks of frames into a fixed grid: ``add`` per chunk, then ``finish`` → (Volume, BoneEchoes).

    Sums and counts live in a float64 window over the y-slabs still being written. Given the poses of all the
    frames up front (``T_all``, what a frames directory's tracking data gives), a slab is turned into uint8 means as
    soon as the last frame that can reach it is in, so the window stays a few centimetres long whatever the scan
    length (memory, and page faults, scale with the sweep's speed, not its length). Without ``T_all`` every slab
    waits for ``finish``.
    """

    def __init__(
        self, grid: VolumeGrid, geometry: ProbeGeometry, config: CompoundingConfig, T_all: np.ndarray | None = None
    ) -> None:
        self.grid, self.geometry, self.config = grid, geometry, config
        self.layout = _layout(geometry, config.spacing_mm)
        ny, nx, nz = grid.shape
        self._slab = nx * nz
        self.data = np.zeros(grid.shape, dtype=np.uint8)
        self.known = np.zeros(grid.shape, dtype=bool)
        # last frame index that can touch each slab (-1: none); slabs are final once frames past it are in
        self._last_frame = np.full(ny, np.iinfo(np.int64).max if T_all is None else -1, dtype=np.int64)
        if T_all is not None:
            ranges = frame_slab_ranges(T_all, geometry, grid)
            for i, (a, b) in enumerate(ranges):
                self._last_frame[a : b + 1] = i  # frames are in order: the last write wins
        self._window = np.zeros(0, dtype=np.float64)
        self._window_lo = 0  # first slab held in the window
        self._done = 0  # slabs [0, _done) are final
        self._echoes: list[BoneEchoes] = []
        self._poses: list[np.ndarray] = []  # every frame's pose, for the echoes' weights
        self._frames = 0

    def add(self, batch: FrameBatch) -> None:
        cfg = self.config
        for start in range(0, len(batch), cfg.chunk_frames):
            part = batch.select(slice(start, start + cfg.chunk_frames))
            sums = block_sums(part.images, self.layout.b)
            self._scatter(part.T_patient_probe, sums)
            self._echoes.append(bone_echoes(sums, part.T_patient_probe, self.layout, cfg, self._frames))
            self._poses.append(np.asarray(part.T_patient_probe, dtype=np.float64))
            self._frames += len(part)
            self._finalise_ready()

    def _linear(self, T: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """Linear voxel index (int64, flat) of every block of every frame."""
        grid, lay = self.grid, self.layout
        _, nx, nz = grid.shape
        s = grid.spacing_mm
        R = T[:, :3, :3] / s
        offset = (T[:, :3, 3] * 1000.0 - grid.origin_mm) / s  # voxel coordinates of the probe origin
        linear = np.zeros(shape, dtype=np.int64)  # bincount's own index type: no conversion copy
        for axis, stride in ((0, nz), (1, nx * nz), (2, 1)):  # x, y, z in P
            col_part = (offset[:, axis, None] + R[:, axis, 0, None] * lay.x_mm[None, :]).astype(np.float32)
            row_part = (R[:, axis, 2, None] * lay.z_mm[None, :]).astype(np.float32)
            coord = row_part[:, :, None] + col_part[:, None, :]
            coord += np.float32(0.5)
            np.floor(coord, out=coord)  # nearest voxel, ties up (rint's ties-to-even would merge voxel pairs)
            index = coord.astype(np.int32)
            if stride != 1:
                index *= np.int32(stride)
            linear += index
        return linear.reshape(-1)

    def _scatter(self, T: np.ndarray, sums: np.ndarray) -> None:
        linear = self._linear(T, sums.shape)
        lo, hi = int(linear.min()), int(linear.max()) + 1
        if lo < 0 or hi > self.grid.voxels:
            raise ReconstructionError("a frame falls outside the volume grid; build the grid from all the poses")
        slab_lo, slab_hi = lo // self._slab, (hi - 1) // self._slab + 1
        if slab_lo < self._done:
            raise ReconstructionError(
                f"frame {self._frames} reaches y-slab {slab_lo}, already finalised; pass the poses of all frames "
                "(T_all) in acquisition order"
            )
        self._hold(slab_lo, slab_hi)
        base = self._window_lo * self._slab
        linear -= lo
        weights = sums.reshape(-1).astype(np.float64)
        weights += _PACK
        self._window[lo - base : hi - base] += np.bincount(linear, weights=weights, minlength=hi - lo)

    def _hold(self, slab_lo: int, slab_hi: int) -> None:
        """Make the window cover slabs [slab_lo, slab_hi) (and what it holds); it grows with room to spare in the
        direction it had to grow, so a steady sweep re-allocates it rarely."""
        held = self._window.size // self._slab
        if self._window.size and self._window_lo <= slab_lo and slab_hi <= self._window_lo + held:
            return
        spare = 64  # slabs
        if not self._window.size:
            start, stop = slab_lo, min(slab_hi + spare, self.grid.shape[0])
        else:
            start, stop = self._window_lo, self._window_lo + held
            if slab_lo < start:
                start = max(slab_lo - spare, self._done)
            if slab_hi > stop:
                stop = min(slab_hi + spare, self.grid.shape[0])
        grown = np.empty((stop - start) * self._slab, dtype=np.float64)
        grown.fill(0.0)  # fault the pages in order; scattered first touches cost ~10x more
        if self._window.size:
            at = (self._window_lo - start) * self._slab
            grown[at : at + self._window.size] = self._window
        self._window, self._window_lo = grown, start

    def _finalise_ready(self) -> None:
        ready = self._done
        ny = self.grid.shape[0]
        while ready < ny and self._last_frame[ready] < self._frames:
            ready += 1
        self._finalise(ready)

    def _finalise(self, ready: int) -> None:
        """Turn slabs [_done, ready) into means and drop them from the window."""
        if ready <= self._done:
            return
        window_slabs = self._window.size // self._slab
        a, b = max(self._done, self._window_lo), min(ready, self._window_lo + window_slabs)
        if b > a:
            block = self._window[(a - self._window_lo) * self._slab : (b - self._window_lo) * self._slab]
            _means_into(block, self.data[a:b], self.known[a:b], self.layout.b**2)
        self._done = ready
        keep_from = max(ready, self._window_lo)
        if keep_from >= self._window_lo + window_slabs:
            self._window, self._window_lo = np.zeros(0, dtype=np.float64), ready
        elif keep_from - self._window_lo > window_slabs // 2:  # compact once half the window is finished
            self._window = self._window[(keep_from - self._window_lo) * self._slab :].copy()
            self._window_lo = keep_from

    def finish(self) -> tuple[Volume, BoneEchoes]:
        self._finalise(self.grid.shape[0])
        data, known = self.data, self.known
        filled = int(known.sum())
        holes = fill_holes(data, known, round(self.config.max_gap_mm / self.grid.spacing_mm))
        echoes = BoneEchoes.concatenate(self._echoes)
        poses = np.concatenate(self._poses) if self._poses else np.zeros((0, 4, 4))
        weights = echo_weights(echoes, poses)
        weighted = BoneEchoes(echoes.points_mm, echoes.level, echoes.frame, echoes.depth_mm, weights)
        return Volume(data, known, self.grid, filled, holes), weighted


def _means_into(total: np.ndarray, data: np.ndarray, known: np.ndarray, block_pixels: int) -> None:
    """Unpack packed sums and counts (flat, slab-major) into uint8 means and the filled mask, a few slabs at a time
    (small temporaries stay in cache)."""
    n_slabs = data.shape[0]
    slab = int(np.prod(data.shape[1:])) if n_slabs else 0
    step = max(1, 500_000 // max(slab, 1))
    for y0 in range(0, n_slabs, step):
        y1 = min(y0 + step, n_slabs)
        t = total[y0 * slab : y1 * slab]
        count = (t * (1.0 / _PACK)).astype(np.int32)  # truncation is floor: totals are positive
        mean = (t - count * _PACK).astype(np.float32)
        scale = count.astype(np.float32)
        scale *= np.float32(block_pixels)
        np.maximum(scale, 1.0, out=scale)
        mean /= scale
        mean += 0.5  # round half up on the cast below
        data[y0:y1] = mean.astype(np.uint8).reshape(data[y0:y1].shape)
        known[y0:y1] = (count > 0).reshape(known[y0:y1].shape)


def fill_holes(data: np.ndarray, known: np.ndarray, max_gap_voxels: int) -> int:
    """Fill, in place, the holes of the volume and return how many voxels were filled.

    A hole is an empty voxel with filled voxels on both sides along some axis within ``max_gap_voxels`` (a gap
    between frames or between the rows of one frame); the volume's outside, where no frame came near, stays empty.
    Holes are filled from the outside in, each voxel with the mean of its filled face-neighbours. Voxels on the
    grid's faces are left alone.
    """
    if max_gap_voxels < 1:
        return 0
    gap = max_gap_voxels
    ny, nx, nz = known.shape
    slab = nx * nz
    block = max(8, 2_000_000 // max(slab, 1))  # y-slabs per block: the masks stay in cache
    found = []
    for y0 in range(0, ny, block):
        y1 = min(y0 + block, ny)
        lo, hi = max(y0 - gap, 0), min(y1 + gap, ny)  # the block plus a halo along y
        holes = _between(known[lo:hi], gap)[y0 - lo : y1 - lo] & ~known[y0:y1]
        # faces of the grid stay as they are (their neighbours would wrap around)
        holes[:, 0, :] = holes[:, -1, :] = False
        holes[:, :, 0] = holes[:, :, -1] = False
        if y0 == 0:
            holes[0] = False
        if y1 == ny:
            holes[-1] = False
        found.append(np.flatnonzero(holes) + y0 * slab)
    index = np.concatenate(found) if found else np.zeros(0, dtype=np.int64)
    flat_data, flat_known = data.reshape(-1), known.reshape(-1)
    filled = 0
    for _ in range(2 * max_gap_voxels):
        if index.size == 0:
            break
        total = np.zeros(index.size, dtype=np.float32)
        count = np.zeros(index.size, dtype=np.float32)
        for stride in (1, nz, nx * nz):
            for neighbour in (index - stride, index + stride):
                seen = flat_known[neighbour]
                total += np.where(seen, flat_data[neighbour], 0)
                count += seen
        ready = count > 0
        if not ready.any():
            break
        flat_data[index[ready]] = np.rint(total[ready] / count[ready]).astype(np.uint8)
        flat_known[index[ready]] = True
        filled += int(ready.sum())
        index = index[~ready]
    return filled


def _between(known: np.ndarray, gap: int) -> np.ndarray:
    """Voxels with a known voxel within ``gap`` on both sides along at least one axis (they may be known too)."""
    between = np.zeros_like(known)
    near_lo = np.empty_like(known)
    near_hi = np.empty_like(known)
    for axis in range(3):
        n = known.shape[axis]
        near_lo.fill(False)
        near_hi.fill(False)
        for k in range(1, min(gap, n - 1) + 1):
            upper = [slice(None)] * 3
            lower = [slice(None)] * 3
            upper[axis], lower[axis] = slice(k, n), slice(0, n - k)
            np.logical_or(near_lo[tuple(upper)], known[tuple(lower)], out=near_lo[tuple(upper)])  # voxel i - k
            np.logical_or(near_hi[tuple(lower)], known[tuple(upper)], out=near_hi[tuple(lower)])  # voxel i + k
        np.logical_and(near_lo, near_hi, out=near_lo)
        between |= near_lo
    return between


def bone_echoes(
    sums: np.ndarray, T: np.ndarray, layout: _BlockLayout, config: CompoundingConfig, first_frame: int
) -> BoneEchoes:
    """Bone surfaces in block-averaged frames: in each column, a bright echo directly above an acoustic shadow that
    lasts to the bottom of the image (bone reflects or absorbs nearly all the energy; soft tissue never does)."""
    block = sums.astype(np.float32) / np.float32(layout.b**2)  # (n, rows, cols) grey levels
    rows = block.shape[1]
    pitch_mm = float(layout.z_mm[1] - layout.z_mm[0]) if rows > 1 else 1.0
    dark = block < config.shadow_level
    dark_to_bottom = np.flip(np.logical_and.accumulate(np.flip(dark, axis=1), axis=1), axis=1)
    start = np.argmax(dark_to_bottom, axis=1)  # first row of the shadow (0 if none: filtered below)
    min_shadow = max(1, round(config.min_shadow_mm / pitch_mm))
    search = max(1, round(config.echo_search_mm / pitch_mm))
    f, c = np.nonzero(dark_to_bottom.any(axis=1) & (start >= search) & (start <= rows - min_shadow))
    r = start[f, c]
    window = np.stack([block[f, r - j, c] for j in range(1, search + 1)], axis=1)
    level = window.max(axis=1)
    bright = level >= config.echo_level
    top_of_brightest = search - 1 - np.argmax(window[:, ::-1], axis=1)  # the shallowest of equally bright rows
    f, c, r = f[bright], c[bright], (r - 1 - top_of_brightest)[bright]
    depth = layout.z_mm[r]
    p_probe = np.stack([layout.x_mm[c], np.zeros(len(c)), depth], axis=1)
    points = np.einsum("nij,nj->ni", T[f, :3, :3], p_probe) + T[f, :3, 3] * 1000.0
    return BoneEchoes(points, level[bright], f.astype(np.int64) + first_frame, depth.astype(np.float32))


def echo_weights(echoes: BoneEchoes, T_patient_probe: np.ndarray) -> np.ndarray:
    """(M,) weight of every echo: the distance [mm] along y that the image plane moved at the echo's point from the
    frame before its own to the frame after (halved; one-sided at the ends), over the median of that distance.

    Why: the bone map counts echoes per area, and a robot sweep is not uniform: the probe slows down and stalls
    for a moment where the back's slope changes, and a stall stacks dozens of frames into one row, which shows as a
    bright band right across the bone map and pulls every vertebral tilt measured over it towards 0. Weighted, the
    map counts echoes per mm of sweep; a uniform sweep keeps weights near 1. ``T_patient_probe`` (N, 4, 4) [m]:
    every frame's pose in acquisition order (``echoes.frame`` indexes them). Weights are clipped to [0, 4] (a frame
    after a jump stands for at most four)."""
    n = len(T_patient_probe)
    if len(echoes.frame) == 0 or n < 2:
        return np.ones(len(echoes.frame))
    f = echoes.frame
    R, t = T_patient_probe[:, :3, :3], T_patient_probe[:, :3, 3] * 1000.0
    p_probe = np.einsum("nji,nj->ni", R[f], echoes.points_mm - t[f])  # the echo in its own frame's probe frame
    before, after = np.maximum(f - 1, 0), np.minimum(f + 1, n - 1)
    y_before = np.einsum("nj,nj->n", R[before, 1, :], p_probe) + t[before, 1]
    y_after = np.einsum("nj,nj->n", R[after, 1, :], p_probe) + t[after, 1]
    step_mm = np.abs(y_after - y_before) / np.maximum(after - before, 1)
    typical = float(np.median(step_mm))
    if not typical > 0.0:
        return np.ones(len(f))
    return np.clip(step_mm / typical, 0.0, 4.0)


def compound(
    chunks: Iterable[FrameBatch],
    grid: VolumeGrid,
    geometry: ProbeGeometry | None = None,
    config: CompoundingConfig | None = None,
    T_all: np.ndarray | None = None,
) -> tuple[Volume, BoneEchoes]:
    """Compound every chunk into ``grid`` (``T_all``: every frame's pose, in order, lets slabs finish early);
    returns the volume and the bone echoes found on the way."""
    compounder = Compounder(grid, geometry or ProbeGeometry(), config or CompoundingConfig(), T_all)
    for batch in chunks:
        compounder.add(batch)
    return compounder.finish()
