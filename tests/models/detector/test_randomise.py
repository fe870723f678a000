"""Domain randomisation: seeded, inside the simulator's physical ranges, and the v1 recipe is unchanged."""

import numpy as np
import pytest

from models.detector.data import make_frames
from models.detector.randomise import (
    FramePerturbation,
    WorldRecipe,
    perturb_frame,
    random_perturbation,
    random_scanner,
)
from models.errors import SpecError


def test_randomised_scanners_vary_and_stay_physical() -> None:
    rng = np.random.default_rng(1)
    configs = [random_scanner(rng, WorldRecipe(world="physics", randomise=True, physics_share=0.8)) for _ in range(200)]
    models = [c.model for c in configs]
    assert 0.7 <= models.count("physics") / len(models) <= 0.9  # the rest legacy
    freqs = np.array([c.frequency_mhz for c in configs])
    gains = np.array([c.gain_db for c in configs])
    assert freqs.min() >= 5.0 and freqs.max() <= 10.0 and freqs.std() > 1.0
    assert gains.min() >= -8.0 and gains.max() <= 6.0 and gains.std() > 2.0
    assert all(12.0 <= c.focus_mm <= 45.0 for c in configs)


def test_without_randomise_the_scanner_is_the_default_of_the_world() -> None:
    rng = np.random.default_rng(1)
    config = random_scanner(rng, WorldRecipe(world="physics"))
    assert config.model == "physics" and config.gain_db == 0.0 and config.frequency_mhz == 7.5
    assert random_perturbation(rng, WorldRecipe()) == FramePerturbation(0.0, 0.0)


def test_perturbation_blurs_along_the_beam_and_adds_noise() -> None:
    image = np.zeros((480, 640), np.uint8)
    image[200, :] = 255  # a horizontal reflector one pixel thick
    assert perturb_frame(image, FramePerturbation(0.0, 0.0), np.random.default_rng(0)) is image
    blurred = perturb_frame(image, FramePerturbation(0.0, 1.0), np.random.default_rng(0))  # 8 pixels of 0.125 mm
    column = blurred[:, 320].astype(float)
    assert np.count_nonzero(column) == 8 and abs(column.sum() - 255.0) < 8.0  # spread down the column, kept
    assert (blurred[:, 0] == blurred[:, 639]).all()  # nothing across the beam
    noisy = perturb_frame(image, FramePerturbation(5.0, 0.0), np.random.default_rng(0))
    assert 2.5 < float(noisy[300:400].astype(float).std()) < 3.4  # N(0, 5) clipped at 0: std = 0.58 σ


def test_bad_recipes_are_refused_naming_the_field() -> None:
    with pytest.raises(SpecError, match=r"world='ct'.*legacy, physics"):
        WorldRecipe(world="ct")
    with pytest.raises(SpecError, match=r"physics_share=1.5 is outside \[0.0, 1.0\]"):
        WorldRecipe(physics_share=1.5)
    with pytest.raises(SpecError, match=r"condition='foggy'.*normal, degraded"):
        make_frames("ci", 0, 1, 1, condition="foggy")


def test_phantoms_and_poses_do_not_depend_on_the_recipe() -> None:
    legacy = make_frames("ci", seed=4, n_phantoms=1, frames_per_phantom=3)
    physics = make_frames("ci", seed=4, n_phantoms=1, frames_per_phantom=3, recipe=WorldRecipe(world="physics"))
    randomised = make_frames(
        "ci", seed=4, n_phantoms=1, frames_per_phantom=3, recipe=WorldRecipe(world="physics", randomise=True)
    )
    np.testing.assert_array_equal(legacy.col_px, physics.col_px)
    np.testing.assert_array_equal(legacy.col_px, randomised.col_px)
    np.testing.assert_array_equal(legacy.force_n, randomised.force_n)
    assert not np.array_equal(legacy.images, physics.images)
    assert not np.array_equal(physics.images, randomised.images)
    again = make_frames(
        "ci", seed=4, n_phantoms=1, frames_per_phantom=3, recipe=WorldRecipe(world="physics", randomise=True)
    )
    np.testing.assert_array_equal(randomised.images, again.images)


def test_the_degraded_condition_presses_lightly_on_thick_tissue() -> None:
    frames = make_frames("ci", seed=4, n_phantoms=1, frames_per_phantom=4, condition="degraded")
    assert ((frames.force_n >= 0.5) & (frames.force_n <= 3.0)).all()
