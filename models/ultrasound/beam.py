"""The point-spread function of the physics model: an axial pulse and a depth-dependent lateral beam.

**Axial.** The pulse-echo RF pulse is the transducer's two-way response times the spectrum of the excitation
(``tx_cycles`` cycles of f₀), then the IQ demodulator's low-pass (zero-phase 5th-order Butterworth at half the
bandwidth, as a scanner's — and MUST's ``rf2iq`` — demodulation does). The response is the generalized normal
window ``exp(-(|f−f₀|/a)^p)`` with -6 dB fractional bandwidth ``B`` and ``p = ln 126 / ln(2/B)`` (flat-topped,
as a backed PZT stack; the definition MUST uses). A plain Gaussian-modulated cosine of the same -6 dB bandwidth
would have a 35 % shorter envelope (0.151 mm FWHM at 7.5 MHz, 60 %) than the field simulator gives for this
transducer (0.23–0.24 mm); this chain gives 0.230 mm. The IQ (baseband) pulse is tabulated in depth (two-way:
depth = c·t/2); :func:`axial_sigma_mm` is the Gaussian's σ, kept for reference.

**Lateral.** The two-way beam of one scanline is the product of the transmit field (the ``tx_elements``
sub-aperture, focused at ``focus_mm``) and the receive field (dynamically focused at every depth over
``depth / f-number`` of the array, capped), each the monochromatic sum over elements of
``directivity(θ)·exp(i k (r − r_focus)) / √r`` — the 2-D Rayleigh–Sommerfeld field of the array at f₀, with the
element directivity ``cos θ · sinc(w sin θ / λ)``. A point's echo at each offset is the spectrum-weighted sum
of the two-way field over nine frequencies across the band — a pulse in time whose delay grows off axis — and the
kernel's magnitude is that pulse's envelope maximum (what a beamformed image of a point shows), its phase the
centre frequency's. It is tabulated once per probe at every ``depth_step_mm`` and
lateral tap, so the first side lobes (the near-reflector clutter) are part of the kernel; the kernel is normalised
so that its lateral sum is 1 (a plane reflector keeps its amplitude).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.ultrasound.acoustics import SPEED_OF_SOUND_M_S, LinearArray

_FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))


def axial_sigma_mm(frequency_mhz: float, bandwidth_fraction: float) -> float:
    """σ [mm] of the Gaussian pulse-echo envelope in depth."""
    sigma_f_hz = bandwidth_fraction * frequency_mhz * 1e6 / _FWHM_PER_SIGMA
    return SPEED_OF_SOUND_M_S / (4.0 * math.pi * sigma_f_hz) * 1e3


def axial_envelope(offset_mm: np.ndarray, sigma_mm: float) -> np.ndarray:
    """The Gaussian pulse's IQ magnitude at depth offsets (peak 1)."""
    return np.exp(-0.5 * (np.asarray(offset_mm) / sigma_mm) ** 2)


@dataclass(frozen=True)
class AxialPulse:
    """The baseband pulse-echo pulse in depth: real (the spectrum is nearly symmetric about f₀), peak 1."""

    offsets_mm: np.ndarray  # fine, symmetric grid
    pulse: np.ndarray

    @property
    def step_mm(self) -> float:
        return float(self.offsets_mm[1] - self.offsets_mm[0])

    def at(self, offset_mm: np.ndarray | float) -> np.ndarray:
        return np.interp(offset_mm, self.offsets_mm, self.pulse, left=0.0, right=0.0)


def axial_pulse(array: LinearArray, step_mm: float = 0.002, half_mm: float = 0.6) -> AxialPulse:
    """The transducer response × the excitation's spectrum × the demodulation low-pass, at baseband, in depth."""
    f0 = array.frequency_mhz
    b = array.bandwidth_fraction
    p = math.log(126.0) / math.log(2.0 / b)
    a = b * f0 / 2.0 / math.log(2.0) ** (1.0 / p)
    f = np.linspace(0.0, 3.0 * f0, 1201)
    response = np.exp(-((np.abs(f - f0) / a) ** p))
    T = array.tx_cycles / f0
    excitation = np.abs(np.sinc(T * (f - f0)) - np.sinc(T * (f + f0)))
    # IQ demodulation: a zero-phase 5th-order Butterworth low-pass at half the bandwidth (filtfilt: |H|²).
    lowpass = 1.0 / (1.0 + (np.abs(f - f0) / (b * f0 / 2.0)) ** 10)
    spectrum = response * excitation * lowpass
    z = np.arange(-half_mm, half_mm + step_mm / 2.0, step_mm)
    t_us = 2.0 * z / (SPEED_OF_SOUND_M_S * 1e-3)  # mm / (mm/µs)
    base = (spectrum[None, :] * np.exp(2j * math.pi * (f - f0)[None, :] * t_us[:, None])).sum(axis=1)
    base = base / np.abs(base).max()
    return AxialPulse(z, np.real(base * np.exp(-1j * np.angle(base[len(z) // 2]))).astype(np.float64))


def _one_way_field(
    array: LinearArray, x_mm: np.ndarray, z_mm: float, aperture_mm: float, focus_mm: float, wavelength_mm: float
) -> np.ndarray:
    """Complex CW field at lateral offsets ``x_mm`` and depth ``z_mm`` of the elements within ``aperture_mm``."""
    k = 2.0 * math.pi / wavelength_mm
    half = aperture_mm / 2.0
    n = max(round(aperture_mm / array.pitch_mm), 1)
    xe = (np.arange(n) - (n - 1) / 2.0) * array.pitch_mm
    xe = xe[np.abs(xe) <= half + 1e-9]
    r_focus = np.hypot(xe, focus_mm)
    dx = x_mm[:, None] - xe[None, :]
    r = np.hypot(dx, z_mm)
    sin_t = dx / r
    cos_t = z_mm / r
    directivity = cos_t * np.sinc(array.element_width_mm * sin_t / wavelength_mm)
    field = directivity * np.exp(1j * k * (r - r_focus[None, :])) / np.sqrt(r)
    return np.asarray(field.sum(axis=1))


@dataclass(frozen=True)
class LateralBeam:
    """Two-way lateral kernels tabulated in depth: ``kernel[d, j]`` at depth ``depths_mm[d]``, offset ``taps_mm[j]``."""

    depths_mm: np.ndarray  # (D,)
    taps_mm: np.ndarray  # (J,) multiples of the line pitch, symmetric
    kernel: np.ndarray  # (D, J) complex64, sum over taps = 1 per depth
    power: np.ndarray  # (D,) Σ|kernel|² per depth (incoherent gain, for speckle)


def lateral_beam(
    array: LinearArray,
    line_pitch_mm: float,
    max_depth_mm: float,
    half_width_mm: float = 2.0,
    depth_step_mm: float = 1.0,
) -> LateralBeam:
    """The tabulated two-way kernel of ``array`` sampled at ``line_pitch_mm`` up to ``half_width_mm`` each side."""
    n_half = max(round(half_width_mm / line_pitch_mm), 1)
    taps = np.arange(-n_half, n_half + 1) * line_pitch_mm
    # Fine lateral grid for the field, then averaged into each tap's cell so a coarse pitch does not alias.
    sub = max(math.ceil(line_pitch_mm / 0.05), 1)
    fine = (taps[:, None] + (np.arange(sub) - (sub - 1) / 2.0)[None, :] * (line_pitch_mm / sub)).ravel()
    depths = np.arange(depth_step_mm, max_depth_mm + depth_step_mm, depth_step_mm)
    kernel = np.empty((len(depths), len(taps)), dtype=np.complex64)
    # Broadband: the echo of a point at each offset is the spectrum-weighted sum over frequencies of the two-way
    # field, a pulse in time; its envelope maximum over time is the profile (what a beamformed image shows).
    rel = np.linspace(-1.0, 1.0, 9) * array.bandwidth_fraction
    weights = np.exp(-0.5 * (rel * _FWHM_PER_SIGMA / array.bandwidth_fraction) ** 2)
    freqs_mhz = array.frequency_mhz * (1.0 + rel)
    wavelengths = array.wavelength_mm / (1.0 + rel)
    times_us = np.linspace(-0.5, 0.5, 41)
    phasors = weights[:, None] * np.exp(-2j * math.pi * freqs_mhz[:, None] * times_us[None, :])  # (F, T)
    for d, z in enumerate(depths):
        fields = np.empty((len(rel), len(fine)), dtype=complex)
        for i, lam in enumerate(wavelengths):
            tx = _one_way_field(array, fine, float(z), array.tx_aperture_mm, array.focus_mm, float(lam))
            rx = _one_way_field(array, fine, float(z), array.rx_aperture_mm(float(z)), float(z), float(lam))
            fields[i] = tx * rx
        envelope = np.abs(fields.T @ phasors).max(axis=1)  # (fine,)
        centre = fields[len(rel) // 2]
        phase = np.exp(1j * (np.angle(centre) - np.angle(centre[len(fine) // 2])))
        two_way = (envelope * phase).reshape(len(taps), sub).mean(axis=1)
        kernel[d] = (two_way / two_way.sum()).astype(np.complex64)
    power = np.sum(np.abs(kernel) ** 2, axis=1).astype(np.float32)
    return LateralBeam(depths, taps, kernel, power)
