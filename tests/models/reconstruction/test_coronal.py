import numpy as np
import pytest

from models.phantom import Phantom
from models.reconstruction.coronal import CoronalConfig, project_coronal
from models.reconstruction.frames import FrameBatch
from models.reconstruction.pipeline import Reconstruction, reconstruct_frames


@pytest.fixture(scope="module")
def rec(partial_sweep: FrameBatch) -> Reconstruction:
    return reconstruct_frames(partial_sweep)


def _distance_to_bone_mm(phantom: Phantom, points_mm: np.ndarray) -> np.ndarray:
    """First-order distance of each point to the nearest bone surface (|u| - 1) / |grad |u||, u = A (p - c)."""
    best = np.full(len(points_mm), np.inf)
    for e in phantom.bones:
        if abs(e.centre_mm[1] - np.median(points_mm[:, 1])) > 80.0:
            continue
        A = e.A_per_mm
        u = (points_mm - e.centre_mm) @ A.T
        norm = np.linalg.norm(u, axis=1)
        grad = np.linalg.norm((u / np.maximum(norm, 1e-9)[:, None]) @ A, axis=1)
        best = np.minimum(best, np.abs(norm - 1.0) / grad)
    return best


def test_bone_echoes_lie_on_the_phantoms_bone_surfaces(phantom: Phantom, rec: Reconstruction) -> None:
    points = rec.echoes.points_mm
    assert len(points) > 2000
    distance = _distance_to_bone_mm(phantom, points)
    assert float(np.percentile(distance, 90)) < 1.0  # within the 0.5 mm block of the echo's top


def test_the_band_follows_the_bone_surface_not_a_flat_slab(phantom: Phantom, rec: Reconstruction) -> None:
    c = rec.coronal
    for level in ("T8", "T9"):  # their arches lie inside the swept 200–270 mm
        lamina = next(p for p in phantom.vertebra(level).parts if p.part == "lamina")
        ix = round((lamina.centre_mm[0] - c.origin_mm[0]) / c.spacing_mm)
        iy = round((lamina.centre_mm[1] - c.origin_mm[1]) / c.spacing_mm)
        surface = float(c.surface_z_mm[iy, ix])
        assert lamina.centre_mm[2] - 2.0 < surface < lamina.centre_mm[2] + 8.0  # on the lamina's back, not 1 cm off
    rows = c.support.any(axis=1)
    assert np.ptp(np.median(c.surface_z_mm[rows], axis=1)) > 3.0  # it changes along the spine (kyphosis)


def test_projection_is_zero_outside_the_data_and_mean_never_exceeds_max(rec: Reconstruction) -> None:
    c = rec.coronal
    assert c.pixels.shape == rec.volume.data.shape[:2] and c.support.any()
    assert np.all(c.pixels[~c.support] == 0)
    mean = project_coronal(rec.volume, rec.echoes, CoronalConfig(projection="mean"))
    assert np.all(mean.pixels[c.support] <= c.pixels[c.support])
    assert float(np.mean(c.pixels[c.support])) > float(np.mean(mean.pixels[c.support])) + 5.0


def test_bone_is_brighter_than_soft_tissue_in_the_image(phantom: Phantom, rec: Reconstruction) -> None:
    c = rec.coronal
    bone = c.bone > 0.3 * float(np.percentile(c.bone[c.bone > 0], 95))
    soft = c.support & (c.bone == 0)
    assert float(np.median(c.pixels[bone & c.support])) > float(np.median(c.pixels[soft])) + 40.0


def test_bad_band_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="band must be thicker"):
        CoronalConfig(band_above_mm=0.0, band_below_mm=0.0)
    with pytest.raises(ValueError, match="allowed: 'max', 'mean'"):
        CoronalConfig(projection="median")  # type: ignore[arg-type]
