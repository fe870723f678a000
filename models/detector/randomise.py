"""Domain randomisation of the training world: which image-formation model, which scanner settings, and what
happens to the image after it is formed (all drawn from a seeded generator).

A real scanner varies what the simulator's defaults fix, so a detector trained on one setting learns that
setting. Per phantom (one simulated scan session) :func:`random_scanner` draws an ``UltrasoundConfig``:

- the image-formation model: ``physics`` with probability ``physics_share``, else ``legacy``;
- gain −8…+6 dB, dynamic range 45–75 dB, TGC fraction 0.70–0.95 (the receive chain);
- centre frequency 5–10 MHz and bandwidth 0.45–0.80 (a linear array's usable band, well inside the acoustics
  table's 1–20 MHz), transmit focus 12–45 mm (the image is 60 mm deep);
- tissue echogenicity and contrast: attenuation 0.35–0.85 dB/cm/MHz, coarse tissue structure 0–8 dB, far
  side-lobe clutter −50…−30 dB, reverberation at the probe face −22…−6 dB (the last four only affect the
  physics model; the legacy model uses attenuation, gain, dynamic range and TGC).

Per frame :func:`perturb_frame` adds electronic noise (σ 0–6 grey levels) and, on a third of the frames, a
breathing blur: the tissue moving up to 1.5 mm along the beam (axial) while the frame is acquired, modelled as
a box blur of that length down the image columns. Probe pressure and patient size are varied by the poses
(force 0.5–20 N) and the phantoms (tissue depth 10–45 mm, BMI 17–35) of :mod:`models.detector.data`.

Every range here stays inside :func:`models.ultrasound.acoustics.check_physics_parameters`; building the config
checks it again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import SpecError
from models.ultrasound.geometry import ProbeGeometry
from models.ultrasound.simulator import MODELS, UltrasoundConfig

WORLDS = MODELS  # "legacy", "physics"


@dataclass(frozen=True)
class WorldRecipe:
    """How training/evaluation frames are formed. The default is the v1 recipe (legacy, fixed scanner)."""

    world: str = "legacy"  # the image-formation model when not randomised
    randomise: bool = False  # draw scanner settings per phantom and perturb each frame
    physics_share: float = 0.8  # with randomise: share of phantoms imaged with the physics model

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise SpecError(f"world={self.world!r} is not a simulator model; allowed: {', '.join(WORLDS)}")
        if not 0.0 <= self.physics_share <= 1.0:
            raise SpecError(f"physics_share={self.physics_share!r} is outside [0.0, 1.0]")


@dataclass(frozen=True)
class FramePerturbation:
    """What happens to one formed frame: additive noise and an axial motion blur."""

    noise_sigma: float  # grey levels (0–255 scale)
    blur_mm: float  # length of the axial box blur; 0 = none


def random_scanner(rng: np.random.Generator, recipe: WorldRecipe) -> UltrasoundConfig:
    """The scanner of one phantom's session under ``recipe``."""
    if not recipe.randomise:
        return UltrasoundConfig(model=recipe.world)
    model = "physics" if rng.random() < recipe.physics_share else "legacy"
    return UltrasoundConfig(
        model=model,
        gain_db=float(rng.uniform(-8.0, 6.0)),
        dynamic_range_db=float(rng.uniform(45.0, 75.0)),
        tgc_fraction=float(rng.uniform(0.70, 0.95)),
        frequency_mhz=float(rng.uniform(5.0, 10.0)),
        bandwidth_fraction=float(rng.uniform(0.45, 0.80)),
        focus_mm=float(rng.uniform(12.0, 45.0)),
        attenuation_db_per_cm_mhz=float(rng.uniform(0.35, 0.85)),
        structure_db=float(rng.uniform(0.0, 8.0)),
        side_lobe_db=float(rng.uniform(-50.0, -30.0)),
        reverberation_db=float(rng.uniform(-22.0, -6.0)),
    )


def random_perturbation(rng: np.random.Generator, recipe: WorldRecipe) -> FramePerturbation:
    """The per-frame perturbation (none unless the recipe randomises)."""
    if not recipe.randomise:
        return FramePerturbation(0.0, 0.0)
    noise = float(rng.uniform(0.0, 6.0))
    blur = float(rng.uniform(0.3, 1.5)) if rng.random() < 1.0 / 3.0 else 0.0
    return FramePerturbation(noise, blur)


def perturb_frame(image_u8: np.ndarray, p: FramePerturbation, rng: np.random.Generator) -> np.ndarray:
    """``image_u8`` (480, 640) with ``p`` applied; returned unchanged (the same array) when ``p`` is a no-op."""
    if p.noise_sigma <= 0.0 and p.blur_mm <= 0.0:
        return image_u8
    img = image_u8.astype(np.float32)
    taps = round(p.blur_mm / ProbeGeometry().pixel_mm)
    if taps > 1:
        # A box blur down each column (axial motion during acquisition), via a cumulative sum; edges repeat.
        pad = np.concatenate([np.repeat(img[:1], taps // 2, 0), img, np.repeat(img[-1:], taps - 1 - taps // 2, 0)])
        c = np.cumsum(np.concatenate([np.zeros((1, img.shape[1]), np.float32), pad]), axis=0)
        img = (c[taps:] - c[:-taps]) / taps
    if p.noise_sigma > 0.0:
        img = img + rng.normal(0.0, p.noise_sigma, size=img.shape).astype(np.float32)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
