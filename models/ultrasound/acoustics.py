"""The one table of acoustic parameters of the physics image-formation model: tissues and the probe.

Tissues (speed of sound, density, attenuation, backscatter) are literature values for soft tissue and bone at
diagnostic frequencies (Duck, *Physical Properties of Tissue*, 1990; Cobbold, *Foundations of Biomedical
Ultrasound*, 2007, tables 1.1 and 4.x; the tissue classes of Bürger et al. 2013); where the literature gives a
range, the value is a modelling choice inside it, marked ``# choice``. ``impedance_mrayl`` = ρ·c.

The probe is a 128-element linear array over the image's 80 mm aperture (pitch 0.625 mm), 7.5 MHz, 60 %
pulse-echo -6 dB bandwidth, a 32-element transmit sub-aperture per scanline focused at ``focus_mm``, and dynamic
receive focusing at f-number 2 (aperture capped at 32 elements). The same numbers drive the pymust reference of
the realism suite (``models/ultrasound/realism/make_reference.py``), so the PSF comparison is like for like.

:func:`check_physics_parameters` is the range check of everything a user can set: a value outside its physical
range raises :class:`~models.errors.AcousticParameterError` naming the field, the value and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from models.errors import AcousticParameterError

SPEED_OF_SOUND_M_S = 1540.0
"""The scanner's assumed speed of sound (depth = c·t/2); tissue speeds only enter the interface physics."""


@dataclass(frozen=True)
class Tissue:
    """One tissue class of the model."""

    name: str
    speed_m_s: float
    density_kg_m3: float
    attenuation_db_cm_mhz: float  # amplitude attenuation, one way, linear in frequency
    backscatter_db: float  # scatterer amplitude re. muscle (diffuse echogenicity)

    @property
    def impedance_mrayl(self) -> float:
        return self.speed_m_s * self.density_kg_m3 / 1e6


TISSUES: dict[str, Tissue] = {
    # gel and the skin's epidermis couple the probe; the dermis is collagen-rich and echogenic
    "gel": Tissue("gel", 1540.0, 1000.0, 0.0, -60.0),
    "skin": Tissue("skin", 1615.0, 1090.0, 1.0, 6.0),  # Duck: c 1600-1700, α 1-2.6  # choice
    "fat": Tissue("fat", 1450.0, 950.0, 0.5, -12.0),  # hypoechoic subcutaneous fat
    "fascia": Tissue("fascia", 1650.0, 1120.0, 1.0, 8.0),  # thoracolumbar fascia, tendon-like  # choice
    "muscle": Tissue("muscle", 1580.0, 1065.0, 0.6, 0.0),  # α 0.6-1.3; the reference echogenicity  # choice
    "cartilage": Tissue("cartilage", 1660.0, 1100.0, 1.5, -6.0),  # facet and costal cartilage
    "bone": Tissue("bone", 3500.0, 1900.0, 7.0, -10.0),  # cortical; c 3000-4000, α 5-20 (Bürger: 7)  # choice
}


@dataclass(frozen=True)
class LinearArray:
    """The transducer (all lengths in mm, frequencies in MHz)."""

    n_elements: int = 128
    pitch_mm: float = 0.625  # 128 × 0.625 = the image's 80 mm aperture
    element_width_mm: float = 0.55
    frequency_mhz: float = 7.5
    bandwidth_fraction: float = 0.60  # pulse-echo -6 dB fractional bandwidth of the transducer
    tx_cycles: float = 1.0  # excitation burst length (cycles of frequency_mhz)
    tx_elements: int = 32  # active transmit sub-aperture per scanline (20 mm)
    focus_mm: float = 25.0  # transmit focus depth
    rx_f_number: float = 2.0  # dynamic receive focusing: aperture = depth / f-number ...
    rx_max_elements: int = 32  # ... up to this many elements

    @property
    def wavelength_mm(self) -> float:
        return SPEED_OF_SOUND_M_S / (self.frequency_mhz * 1e6) * 1e3

    @property
    def tx_aperture_mm(self) -> float:
        return self.tx_elements * self.pitch_mm

    def rx_aperture_mm(self, depth_mm: float) -> float:
        return min(depth_mm / self.rx_f_number, self.rx_max_elements * self.pitch_mm)


def reflection_coefficient(z1_mrayl: float, z2_mrayl: float, c1_m_s: float, c2_m_s: float, cos_i: float) -> float:
    """Pressure reflection coefficient |R| of a plane interface from medium 1 into 2 at incidence cos θᵢ.

    ``R = (Z₂ cos θᵢ − Z₁ cos θₜ) / (Z₂ cos θᵢ + Z₁ cos θₜ)`` with Snell's ``sin θₜ = (c₂/c₁) sin θᵢ``; beyond
    the critical angle (c₂ > c₁) the reflection is total (|R| = 1).
    """
    cos_i = min(max(cos_i, 0.0), 1.0)
    sin_t = c2_m_s / c1_m_s * math.sqrt(max(1.0 - cos_i * cos_i, 0.0))
    if sin_t >= 1.0:
        return 1.0
    cos_t = math.sqrt(1.0 - sin_t * sin_t)
    return abs((z2_mrayl * cos_i - z1_mrayl * cos_t) / (z2_mrayl * cos_i + z1_mrayl * cos_t))


def _check(field: str, value: float, lo: float, hi: float, lo_open: bool = False) -> None:
    bad = not math.isfinite(value) or value > hi or (value <= lo if lo_open else value < lo)
    if bad:
        bracket = "(" if lo_open else "["
        raise AcousticParameterError(f"{field}={value!r} is outside the physical range {bracket}{lo}, {hi}]")


def check_physics_parameters(
    *,
    frequency_mhz: float,
    bandwidth_fraction: float,
    attenuation_db_per_cm_mhz: float,
    focus_mm: float,
    depth_mm: float,
    tx_elements: int,
    rx_f_number: float,
    dynamic_range_db: float,
    tgc_fraction: float,
    side_lobe_db: float,
    reverberation_db: float,
) -> None:
    """Raise :class:`AcousticParameterError` for the first parameter outside its physical range."""
    _check("frequency_mhz", frequency_mhz, 1.0, 20.0)
    _check("bandwidth_fraction", bandwidth_fraction, 0.0, 1.5, lo_open=True)
    _check("attenuation_db_per_cm_mhz", attenuation_db_per_cm_mhz, 0.0, 5.0)
    _check("focus_mm", focus_mm, 0.0, depth_mm, lo_open=True)
    _check("tx_elements", float(tx_elements), 1.0, float(LinearArray().n_elements))
    _check("rx_f_number", rx_f_number, 0.5, 10.0)
    _check("dynamic_range_db", dynamic_range_db, 0.0, 120.0, lo_open=True)
    _check("tgc_fraction", tgc_fraction, 0.0, 1.0)
    _check("side_lobe_db", side_lobe_db, -80.0, -10.0)
    _check("reverberation_db", reverberation_db, -80.0, 0.0)
