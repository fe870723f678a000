"""The pymust reference of the realism suite: PSF widths of the model's transducer, from first principles.

``python -m models.ultrasound.realism.make_reference`` writes ``psf_reference.json`` beside this file. For each
depth it simulates, with pymust's ``simus`` (the MUST toolbox's frequency-domain field of a linear array), the RF
of the 128 elements after one focused transmit of the 32-element sub-aperture centred on the scanline (the
:class:`~models.ultrasound.acoustics.LinearArray` of the physics model, focus at its ``focus_mm``), for a single
point scatterer placed at lateral offsets around the scanline; demodulates it (``rf2iq``) and beamforms the
scanline with ``dasmtx`` (dynamic receive, the same f-number). The envelope's maximum per offset is the two-way
lateral beam profile of that scanline (what a line-by-line scanner images); the envelope along depth at offset 0
is the axial profile. Their -6 dB full widths are stored.

pymust is a test/dev dependency (``pip install -e .[dev]``); this module imports it only when run. One depth
takes ≈ 10 s.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.ultrasound.acoustics import SPEED_OF_SOUND_M_S, LinearArray

REFERENCE_PATH = Path(__file__).with_name("psf_reference.json")
DEPTHS_MM = (10.0, 20.0, 30.0, 40.0)
LATERAL_OFFSETS_MM = np.round(np.arange(-1.6, 1.6001, 0.05), 4)


@dataclass(frozen=True)
class PsfWidths:
    depth_mm: float
    lateral_fwhm_mm: float
    axial_fwhm_mm: float


def fwhm(positions: np.ndarray, values: np.ndarray) -> float:
    """Full width at half maximum of a single-peaked profile (linear interpolation of both crossings)."""
    v = np.asarray(values, dtype=float)
    x = np.asarray(positions, dtype=float)
    k = int(np.argmax(v))
    half = v[k] / 2.0
    left = k
    while left > 0 and v[left - 1] > half:
        left -= 1
    right = k
    while right < len(v) - 1 and v[right + 1] > half:
        right += 1
    if left == 0 or right == len(v) - 1:
        raise ValueError("the profile does not fall to half its maximum inside the sampled range")
    xl = x[left - 1] + (half - v[left - 1]) * (x[left] - x[left - 1]) / (v[left] - v[left - 1])
    xr = x[right] + (half - v[right]) * (x[right + 1] - x[right]) / (v[right + 1] - v[right])
    return float(xr - xl)


def pymust_param(array: LinearArray) -> Any:
    """pymust's ``Param`` of ``array`` (c = 1540 m/s, fs = 8 f₀, no attenuation, receive f-number)."""
    import pymust

    param = pymust.utils.Param()
    param.fc = array.frequency_mhz * 1e6
    param.pitch = array.pitch_mm * 1e-3
    param.width = array.element_width_mm * 1e-3
    param.kerf = param.pitch - param.width
    param.Nelements = array.n_elements
    param.bandwidth = array.bandwidth_fraction * 100.0
    param.c = SPEED_OF_SOUND_M_S
    param.fs = 8 * param.fc
    param.attenuation = 0.0
    param.fnumber = array.rx_f_number
    return param


def _tx_delays(array: LinearArray, param: Any) -> np.ndarray:
    import pymust

    delays = np.asarray(pymust.txdelay(0.0, array.focus_mm * 1e-3, param), dtype=float).reshape(1, -1).copy()
    xe_mm = (np.arange(array.n_elements) - (array.n_elements - 1) / 2.0) * array.pitch_mm
    delays[0, np.abs(xe_mm) > array.tx_aperture_mm / 2.0] = np.nan  # the sub-aperture transmits, the rest is off
    return delays


def _envelope(param: Any, delays: np.ndarray, x_mm: float, z_mm: float, zs_mm: np.ndarray) -> np.ndarray:
    """|beamformed IQ| on scanline x = 0 at depths ``zs_mm`` for one unit scatterer at (x_mm, z_mm)."""
    import pymust

    rf = pymust.simus(np.array([x_mm * 1e-3]), np.array([z_mm * 1e-3]), np.array([1.0]), delays, param)[0]
    iq = pymust.rf2iq(rf, param)
    param.TXdelay = delays  # (simus stores it too; NaN delays make dasmtx's consistency check fail if passed twice)
    M = pymust.dasmtx(iq, np.zeros_like(zs_mm), zs_mm * 1e-3, param)
    return np.abs(M @ iq.flatten(order="F"))


def psf_widths(depth_mm: float, array: LinearArray | None = None) -> PsfWidths:
    """The pymust two-way PSF widths of ``array`` at ``depth_mm``."""
    array = array or LinearArray()
    param = pymust_param(array)
    delays = _tx_delays(array, param)
    window = depth_mm + np.arange(-0.3, 0.3001, 0.02)
    lateral = np.array([_envelope(param, delays, float(d), depth_mm, window).max() for d in LATERAL_OFFSETS_MM])
    axis = depth_mm + np.arange(-0.6, 0.6001, 0.005)
    axial = _envelope(param, delays, 0.0, depth_mm, axis)
    return PsfWidths(depth_mm, fwhm(LATERAL_OFFSETS_MM, lateral), fwhm(axis, axial))


def main() -> None:
    from importlib.metadata import version

    rows = [psf_widths(d) for d in DEPTHS_MM]
    array = LinearArray()
    doc = {
        "generator": "models/ultrasound/realism/make_reference.py",
        "pymust_version": version("pymust"),
        "transducer": {k: getattr(array, k) for k in array.__dataclass_fields__},
        "speed_of_sound_m_s": SPEED_OF_SOUND_M_S,
        "psf": [
            {
                "depth_mm": r.depth_mm,
                "lateral_fwhm_mm": round(r.lateral_fwhm_mm, 4),
                "axial_fwhm_mm": round(r.axial_fwhm_mm, 4),
            }
            for r in rows
        ],
    }
    REFERENCE_PATH.write_text(json.dumps(doc, indent=2) + "\n")
    json.dump(doc["psf"], sys.stdout, indent=2)


if __name__ == "__main__":
    main()
