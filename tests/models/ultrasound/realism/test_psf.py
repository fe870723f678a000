"""Lateral and axial resolution of the physics model against pymust (the MUST toolbox's field simulator).

The reference widths (``models/ultrasound/realism/psf_reference.json``) were computed by
``python -m models.ultrasound.realism.make_reference`` for the model's transducer (128 elements, 0.625 mm pitch,
0.55 mm elements, 7.5 MHz, 60 % bandwidth, 32-element transmit focused at 25 mm, receive f-number 2). Here the
imager images point reflectors at those depths on a fine grid; its -6 dB widths must be within 15 %.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from models.ultrasound.acoustics import LinearArray
from models.ultrasound.realism.make_reference import REFERENCE_PATH, fwhm, psf_widths
from tests.models.ultrasound.realism.conftest import faces, imager, muscle_medium

TOLERANCE = 0.15


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(REFERENCE_PATH.read_text())


@pytest.fixture(scope="module")
def measured(reference: dict) -> dict[float, tuple[float, float]]:
    depths = [row["depth_mm"] for row in reference["psf"]]
    im = imager(aperture_mm=6.02, depth_mm=45.0, line_pitch_mm=0.02, sample_mm=0.01, speckle=False)
    points = np.array([[0.0, d, 1.0] for d in depths])
    face, ez = faces(im)
    env = im.form(muscle_medium(im.n_lines, points=points), face, ez).envelope.astype(float)
    centre = int(np.argmin(np.abs(im.line_x_mm)))
    out = {}
    for d in depths:
        rows = np.abs(im.sample_z_mm - d) <= 0.3
        lateral = env[rows].max(axis=0)
        window = np.abs(im.sample_z_mm - d) <= 0.6
        axial = env[window, centre]
        out[d] = (fwhm(im.line_x_mm, lateral), fwhm(im.sample_z_mm[window], axial))
    return out


def test_reference_is_for_this_transducer(reference: dict) -> None:
    array = LinearArray()
    assert reference["transducer"] == {k: getattr(array, k) for k in array.__dataclass_fields__}


def test_lateral_and_axial_fwhm_within_15_percent_of_pymust(reference: dict, measured: dict) -> None:
    print("depth  lateral model/pymust   axial model/pymust")
    for row in reference["psf"]:
        lat, ax = measured[row["depth_mm"]]
        print(f"{row['depth_mm']:5.0f}  {lat:.3f}/{row['lateral_fwhm_mm']:.3f}  {ax:.3f}/{row['axial_fwhm_mm']:.3f}")
    for row in reference["psf"]:
        lat, ax = measured[row["depth_mm"]]
        assert abs(lat / row["lateral_fwhm_mm"] - 1.0) <= TOLERANCE, row
        assert abs(ax / row["axial_fwhm_mm"] - 1.0) <= TOLERANCE, row


def test_lateral_width_depends_on_focus() -> None:
    """Moving the transmit focus changes the beam there: the kernel is the array's field, not a fixed blur."""
    from models.ultrasound.beam import lateral_beam

    at = {}
    for focus in (15.0, 35.0):
        beam = lateral_beam(LinearArray(focus_mm=focus), 0.02, 40.0, half_width_mm=2.0)
        row = int(np.argmin(np.abs(beam.depths_mm - 15.0)))
        at[focus] = fwhm(beam.taps_mm, np.abs(beam.kernel[row]))
    assert at[15.0] < 0.85 * at[35.0]


@pytest.mark.slow
def test_stored_reference_comes_from_pymust(reference: dict) -> None:
    """Regenerate one depth with pymust (≈ 30 s): the stored file is pymust's output, not typed-in numbers."""
    row = next(r for r in reference["psf"] if r["depth_mm"] == 20.0)
    fresh = psf_widths(20.0)
    assert fresh.lateral_fwhm_mm == pytest.approx(row["lateral_fwhm_mm"], rel=0.01)
    assert fresh.axial_fwhm_mm == pytest.approx(row["axial_fwhm_mm"], rel=0.01)
