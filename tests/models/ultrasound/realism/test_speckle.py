"""Fully developed speckle: in homogeneous tissue the envelope (before log compression) is Rayleigh, SNR 1.91."""

from __future__ import annotations

import math

import numpy as np

from tests.models.ultrasound.realism.conftest import faces, imager, muscle_medium

RAYLEIGH_SNR = math.sqrt(math.pi / (4.0 - math.pi))  # 1.913


def test_envelope_snr_in_homogeneous_tissue_is_rayleigh() -> None:
    im = imager(structure_db=0.0)
    medium = muscle_medium(im.n_lines)
    rows = (im.sample_z_mm > 5.0) & (im.sample_z_mm < 55.0)
    snrs = []
    for y in (0.0, 3.0, 6.0, 9.0):  # independent elevations of the tissue-fixed scatterers
        face, ez = faces(im, y)
        env = im.form(medium, face, ez).envelope[rows][:, 20:-20].astype(float)
        # Per 4 mm depth band (attenuation, TGC and the beam vary with depth, not within a band).
        for band in np.array_split(env, 12, axis=0):
            band = band / band.mean(axis=1, keepdims=True)
            snrs.append(band.mean() / band.std())
    snr = float(np.mean(snrs))
    print(f"envelope SNR {snr:.3f} (Rayleigh {RAYLEIGH_SNR:.3f}); per band {min(snrs):.3f}..{max(snrs):.3f}")
    assert abs(snr - 1.91) <= 0.15
    assert min(snrs) > 1.91 - 0.3 and max(snrs) < 1.91 + 0.3


def test_tissue_structure_makes_speckle_less_regular() -> None:
    """The coarse structure (fat lobules, septa) is what breaks Rayleigh statistics in real tissue: SNR drops."""
    im = imager(structure_db=6.0)
    face, ez = faces(im)
    env = im.form(muscle_medium(im.n_lines), face, ez).envelope[160:200, 20:-20].astype(float)
    env = env / env.mean(axis=1, keepdims=True)
    assert env.mean() / env.std() < 1.91 - 0.15
