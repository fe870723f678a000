"""The physics model inside the simulator: same API and truth as legacy, deterministic, bone and shadow visible."""

from __future__ import annotations

import numpy as np
import pytest

from models.phantom import Phantom
from models.ultrasound import UltrasoundConfig, UltrasoundFrame, UltrasoundSimulator, probe_pose_on_skin


@pytest.fixture(scope="module")
def physics(phantom: Phantom) -> UltrasoundSimulator:
    return UltrasoundSimulator(phantom, UltrasoundConfig(model="physics"))


def _on_tip(
    phantom: Phantom, sim: UltrasoundSimulator, level: str, dx: float = 0.0, force: float = 10.0
) -> UltrasoundFrame:
    tip = phantom.vertebra(level).sp_tip_mm
    T = probe_pose_on_skin(phantom, tip[0] + dx, tip[1], press_mm=force / phantom.contact_stiffness_n_m * 1000.0)
    return sim.render(T, force)


def test_default_model_is_legacy() -> None:
    assert UltrasoundConfig().model == "legacy"


def test_frame_and_truth_match_legacy(phantom: Phantom, sim: UltrasoundSimulator, physics: UltrasoundSimulator) -> None:
    a, b = _on_tip(phantom, sim, "L3"), _on_tip(phantom, physics, "L3")
    assert b.image.shape == (480, 640) and b.image.dtype == np.uint8
    assert a.spinous is not None and b.spinous is not None
    assert b.spinous.level == a.spinous.level
    assert b.spinous.depth_mm == pytest.approx(a.spinous.depth_mm, abs=1e-6)
    assert abs(b.spinous.col_px - a.spinous.col_px) < 1e-6
    assert b.coupled_columns.shape == (640,)


def test_same_pose_same_image_from_a_new_simulator(phantom: Phantom, physics: UltrasoundSimulator) -> None:
    a = _on_tip(phantom, physics, "T8", dx=3.0)
    b = _on_tip(phantom, UltrasoundSimulator(phantom, UltrasoundConfig(model="physics")), "T8", dx=3.0)
    np.testing.assert_array_equal(a.image, b.image)


def test_bone_cap_is_bright_and_the_shadow_is_dark_but_not_black(
    phantom: Phantom, physics: UltrasoundSimulator
) -> None:
    frame = _on_tip(phantom, physics, "L3")
    sp = frame.spinous
    assert sp is not None
    r, c = round(sp.row_px), round(sp.col_px)
    img = frame.image.astype(float)
    cap = img[r - 3 : r + 4, c - 4 : c + 5].max()
    tissue_above = img[r - 60 : r - 20, c - 40 : c + 40].mean()
    shadow = img[r + 40 : r + 80, c - 8 : c + 9].mean()
    beside = img[r + 40 : r + 80, c - 160 : c - 120].mean()
    assert cap > tissue_above + 60
    assert shadow < 0.6 * beside
    # Soft edge: the lateral PSF spreads the shadow's border over several columns (legacy cuts it in one).
    row = img[r + 40 : r + 80].mean(axis=0)
    assert np.count_nonzero((row > shadow + 5) & (row < beside - 5)) >= 2


def test_low_force_dims_the_image(phantom: Phantom, physics: UltrasoundSimulator) -> None:
    full, low = _on_tip(phantom, physics, "L2", force=10.0), _on_tip(phantom, physics, "L2", force=1.5)
    assert low.force_factor < full.force_factor
    assert low.image[100:300].mean() < full.image[100:300].mean()


def test_half_scale_grid_still_shows_the_bone(phantom: Phantom) -> None:
    """render_scale 0.5 (the ≥ 30 frames/s setting): 160 lines × 240 samples, upsampled; the cap stays bright."""
    half = UltrasoundSimulator(phantom, UltrasoundConfig(model="physics", render_scale=0.5))
    frame = _on_tip(phantom, half, "L3")
    assert frame.image.shape == (480, 640)
    sp = frame.spinous
    assert sp is not None
    r, c = round(sp.row_px), round(sp.col_px)
    img = frame.image.astype(float)
    assert img[r - 4 : r + 5, c - 4 : c + 5].max() > img[r - 60 : r - 20, c - 40 : c + 40].mean() + 60
