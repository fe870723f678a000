"""Bone against the impedance model, computed here from the tissue table (not with the model's own helpers).

- The bone echo versus incidence angle: Fresnel pressure reflection of the muscle–bone interface with Snell's
  law (total reflection past the critical angle), times the share of a tilted mirror's echo that returns to the
  aperture (Gaussian in 2θ over the receive half-angle atan(1/2F#)) plus the rough-surface diffuse share ρ·cosθ.
- The shadow: behind a bone slab of thickness T the speckle is weaker by (1 − R²)² (in and out) times the
  extra two-way attenuation 2·(α_bone − α_muscle)·f·T; inside bone it decays at 2·α_bone·f.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.ultrasound.acoustics import TISSUES
from tests.models.ultrasound.realism.conftest import faces, imager, muscle_medium

F_MHZ = 7.5
ROUGHNESS = 0.15
RX_F_NUMBER = 2.0
BONE_DEPTH_MM = 20.0625  # on a sample centre (0.125 mm samples)


def fresnel(theta: float) -> float:
    m, b = TISSUES["muscle"], TISSUES["bone"]
    z1, z2 = m.speed_m_s * m.density_kg_m3, b.speed_m_s * b.density_kg_m3
    sin_t = b.speed_m_s / m.speed_m_s * math.sin(theta)
    if sin_t >= 1.0:
        return 1.0
    cos_t = math.sqrt(1.0 - sin_t**2)
    return abs((z2 * math.cos(theta) - z1 * cos_t) / (z2 * math.cos(theta) + z1 * cos_t))


def expected_echo(theta: float) -> float:
    theta_ap = math.atan(1.0 / (2.0 * RX_F_NUMBER))
    returned = (1.0 - ROUGHNESS) * math.exp(-0.5 * (2.0 * theta / theta_ap) ** 2) + ROUGHNESS * math.cos(theta)
    return fresnel(theta) * returned


def db(x: float) -> float:
    return 20.0 * math.log10(x)


@pytest.fixture(scope="module")
def echoes() -> dict[float, float]:
    im = imager(speckle=False, depth_mm=30.0)
    face, ez = faces(im)
    row = int(np.argmin(np.abs(im.sample_z_mm - BONE_DEPTH_MM)))
    gain = float(im.row_gain[row])
    out = {}
    for deg in (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0):
        cos = math.cos(math.radians(deg))
        env = im.form(muscle_medium(im.n_lines, [(BONE_DEPTH_MM, 29.0, cos)]), face, ez).envelope
        out[deg] = float(np.median(env[row - 2 : row + 3, 40:-40].max(axis=0))) / gain
    return out


def test_bone_echo_at_normal_incidence_is_the_impedance_reflection(echoes: dict[float, float]) -> None:
    alpha = TISSUES["muscle"].attenuation_db_cm_mhz
    path_loss = 10.0 ** (-2.0 * alpha * F_MHZ * (BONE_DEPTH_MM / 10.0) / 20.0)
    expected = expected_echo(0.0) * path_loss
    print(f"normal-incidence bone echo {db(echoes[0.0]):.2f} dB, impedance model {db(expected):.2f} dB")
    assert abs(db(echoes[0.0]) - db(expected)) <= 0.5


def test_bone_echo_versus_incidence_angle(echoes: dict[float, float]) -> None:
    print("angle  model dB  impedance model dB (re. normal incidence)")
    for deg, e in echoes.items():
        ref = db(expected_echo(math.radians(deg)) / expected_echo(0.0))
        print(f"{deg:5.0f}  {db(e / echoes[0.0]):8.2f}  {ref:8.2f}")
        assert abs(db(e / echoes[0.0]) - ref) <= 0.5, deg
    assert echoes[20.0] < 0.3 * echoes[0.0]  # a tilted smooth bone sends its echo away from the probe


@pytest.mark.parametrize("thickness_mm", [0.5, 1.0, 2.0])
def test_shadow_behind_a_bone_slab_is_partial_and_matches_transmission(thickness_mm: float) -> None:
    im = imager(depth_mm=30.0, noise=False)  # the electronic noise floor is not part of the impedance model
    band = (im.sample_z_mm > 20.0) & (im.sample_z_mm < 28.0)  # below the slab, above its first multiple (30 mm)
    top = 15.0
    ratios = []
    for y in (0.0, 4.0):
        face, ez = faces(im, y)
        clear = im.form(muscle_medium(im.n_lines), face, ez).envelope[band].astype(float)
        slab = im.form(muscle_medium(im.n_lines, [(top, top + thickness_mm, 1.0)]), face, ez).envelope[band]
        ratios.append(float(np.mean(slab[:, 40:-40]) / np.mean(clear[:, 40:-40])))
    m, b = TISSUES["muscle"], TISSUES["bone"]
    z1, z2 = m.impedance_mrayl, b.impedance_mrayl
    r = (z2 - z1) / (z2 + z1)
    extra_db = 2.0 * (b.attenuation_db_cm_mhz - m.attenuation_db_cm_mhz) * F_MHZ * thickness_mm / 10.0
    expected = (1.0 - r * r) ** 2 * 10.0 ** (-extra_db / 20.0)
    ratio = float(np.mean(ratios))
    print(f"T={thickness_mm} mm: behind/clear {db(ratio):.2f} dB, impedance model {db(expected):.2f} dB")
    assert abs(db(ratio) - db(expected)) <= 0.3
    assert ratio > 1e-3  # partial: the beam goes through a thin cortex


def test_speckle_inside_bone_decays_at_the_bone_attenuation() -> None:
    im = imager(depth_mm=30.0, noise=False)
    face, ez = faces(im)
    env = im.form(muscle_medium(im.n_lines, [(10.0, 29.0, 1.0)]), face, ez).envelope.astype(float)
    z = im.sample_z_mm
    inside = (z > 12.0) & (z < 15.0)  # past the comet tail (4 echoes every 0.44 mm) and its clutter
    level_db = 20.0 * np.log10(env[inside][:, 40:-40].mean(axis=1) / im.row_gain[inside])
    slope_db_mm = float(np.polyfit(z[inside], level_db, 1)[0])
    expected = -2.0 * TISSUES["bone"].attenuation_db_cm_mhz * F_MHZ / 10.0
    print(f"decay inside bone {slope_db_mm:.2f} dB/mm, impedance model {expected:.2f} dB/mm")
    assert slope_db_mm == pytest.approx(expected, rel=0.1)
