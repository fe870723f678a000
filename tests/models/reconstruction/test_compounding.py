import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from models.reconstruction.compounding import (
    CompoundingConfig,
    block_sums,
    compound,
    grid_for_poses,
)
from models.reconstruction.errors import ReconstructionError
from models.reconstruction.frames import FrameBatch
from models.ultrasound.geometry import ProbeGeometry
from tests.models.reconstruction.conftest import frame, identity_pose

G = ProbeGeometry()


def field(p_mm: np.ndarray) -> np.ndarray:
    """A smooth grey-level field in P (periods of 20–30 mm, so a 0.5 mm voxel's mean is its centre's value)."""
    x, y, z = p_mm[..., 0], p_mm[..., 1], p_mm[..., 2]
    return (
        128.0
        + 45.0 * np.sin(2 * np.pi * x / 25.0)
        + 35.0 * np.cos(2 * np.pi * z / 30.0)
        + 35.0 * np.sin(2 * np.pi * y / 20.0)
    )


def tilted_sweep(n: int, step_mm: float, tilts_deg: tuple[float, float, float]) -> FrameBatch:
    """Frames whose pixels show ``field`` at their own position: the probe tilted about its x, y, z axes."""
    rows, cols = np.meshgrid(np.arange(G.height_px), np.arange(G.width_px), indexing="ij")
    tilt = Rotation.from_euler("xyz", tilts_deg, degrees=True).as_matrix()
    frames = []
    for i in range(n):
        T = identity_pose(x_mm=3.0, y_mm=100.0 + i * step_mm, z_mm=80.0)
        T[:3, :3] = T[:3, :3] @ tilt
        p_mm = G.pixel_to_patient_m(T, rows, cols) * 1000.0
        image = np.clip(np.rint(field(p_mm)), 0, 255).astype(np.uint8)
        frames.append(frame(image, T, time_s=0.1 * i))
    return FrameBatch.from_frames(frames)


def _centres(grid_shape: tuple[int, int, int], origin: np.ndarray, s: float) -> np.ndarray:
    iy, ix, iz = np.meshgrid(*(np.arange(n) for n in grid_shape), indexing="ij")
    return np.stack([origin[0] + ix * s, origin[1] + iy * s, origin[2] + iz * s], axis=-1)


def test_every_voxel_gets_the_field_at_its_own_centre_whatever_the_probe_tilt() -> None:
    batch = tilted_sweep(40, 0.3, (12.0, -6.0, 4.0))
    cfg = CompoundingConfig(spacing_mm=0.5)
    grid = grid_for_poses(batch.T_patient_probe, G, cfg)
    volume, _ = compound([batch], grid, G, cfg)
    centres = _centres(grid.shape, grid.origin_mm, grid.spacing_mm)
    measured = volume.known & (volume.data > 0)
    assert measured.sum() > 400_000

    def median_error(offset_mm: np.ndarray) -> float:
        truth = field(centres[measured] + offset_mm)
        return float(np.median(np.abs(volume.data[measured].astype(float) - truth)))

    # nearest-neighbour placement is off by at most half a voxel: ~1 grey level where the field changes by up to
    # 15 per mm; a volume one voxel out in any axis is several times worse
    here = median_error(np.zeros(3))
    assert here < 1.5
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = grid.spacing_mm
        assert median_error(shift) > 2.0 * here and median_error(-shift) > 2.0 * here


def test_overlapping_pixels_are_averaged() -> None:
    T = identity_pose(y_mm=50.0, z_mm=70.0)
    batch = FrameBatch.from_frames(
        [frame(np.full((480, 640), 100, np.uint8), T), frame(np.full((480, 640), 201, np.uint8), T, 0.1)]
    )
    cfg = CompoundingConfig()
    volume, _ = compound([batch], grid_for_poses(batch.T_patient_probe, G, cfg), G, cfg)
    values = np.unique(volume.data[volume.known])
    assert values.tolist() == [151]  # (100 + 201) / 2 = 150.5, rounded half up


def test_gaps_between_frames_are_filled_up_to_the_allowed_width_only() -> None:
    for step_mm, expect_filled in ((1.0, True), (3.0, False)):
        batch = FrameBatch.from_frames(
            [frame(np.full((480, 640), 90, np.uint8), identity_pose(y_mm=i * step_mm, z_mm=70.0)) for i in range(6)]
        )
        cfg = CompoundingConfig(spacing_mm=0.5, max_gap_mm=1.5)
        grid = grid_for_poses(batch.T_patient_probe, G, cfg)
        volume, _ = compound([batch], grid, G, cfg)
        ix, iz = grid.shape[1] // 2, grid.shape[2] // 2
        first = round((0.0 - grid.origin_mm[1]) / 0.5)
        last = round((5 * step_mm - grid.origin_mm[1]) / 0.5)
        column = volume.known[first : last + 1, ix, iz]
        assert bool(column.all()) is expect_filled
        assert volume.known[0, ix, iz] == volume.known[first - 1, ix, iz] == False  # noqa: E712  nothing outside
        if expect_filled:
            assert volume.hole_filled_voxels > 0 and np.all(volume.data[first : last + 1, ix, iz] == 90)


def test_finishing_slabs_early_gives_the_same_volume() -> None:
    batch = tilted_sweep(30, 0.4, (20.0, 3.0, -5.0))
    cfg = CompoundingConfig(chunk_frames=7)
    grid = grid_for_poses(batch.T_patient_probe, G, cfg)
    early, _ = compound(
        [batch.select(slice(0, 13)), batch.select(slice(13, None))], grid, G, cfg, T_all=batch.T_patient_probe
    )
    late, _ = compound([batch], grid, G, cfg)
    np.testing.assert_array_equal(early.known, late.known)
    np.testing.assert_array_equal(early.data, late.data)


def test_a_grid_too_large_is_refused_with_the_reason() -> None:
    T = identity_pose()
    far = identity_pose(y_mm=900.0)  # 0.9 m away: a wrong unit or a bad pose
    with pytest.raises(ReconstructionError, match=r"voxels at 0\.5 mm; at most 1,000,000"):
        grid_for_poses(np.stack([T, far]), G, CompoundingConfig(max_voxels=1_000_000))
    with pytest.raises(ReconstructionError, match="no frames"):
        grid_for_poses(np.zeros((0, 4, 4)), G, CompoundingConfig())


def test_block_sums_are_exact(rng: np.random.Generator | None = None) -> None:
    images = np.random.default_rng(0).integers(0, 256, (3, 480, 640), dtype=np.uint8)
    for b in (1, 2, 4, 8):
        expected = images.reshape(3, 480 // b, b, 640 // b, b).astype(np.int64).sum(axis=(2, 4))
        np.testing.assert_array_equal(block_sums(images, b), expected)


def test_bone_echoes_are_bright_echoes_over_a_shadow_to_the_bottom() -> None:
    image = np.full((480, 640), 120, np.uint8)
    image[200:212, 300:340] = 240  # a bone surface 25 mm deep, 5 mm wide ...
    image[212:, 300:340] = 5  # ... with its acoustic shadow
    image[300:310, 100:140] = 250  # a bright soft-tissue echo without a shadow: not bone
    T = identity_pose(y_mm=10.0, z_mm=60.0)
    batch = FrameBatch.from_frames([frame(image, T)])
    cfg = CompoundingConfig()
    _, echoes = compound([batch], grid_for_poses(batch.T_patient_probe, G, cfg), G, cfg)
    assert len(echoes.points_mm) == 40 // 4  # one per 0.5 mm column over the 5 mm
    np.testing.assert_allclose(echoes.depth_mm, 25.25, atol=0.6)  # the top of the bright band
    lateral = -(echoes.points_mm[:, 0] - 0.0)  # probe x = -P x for this pose
    assert lateral.min() > G.lateral_mm(299) and lateral.max() < G.lateral_mm(340)
