"""The second look at disagreeing tilts: the image decides, not the neighbours (stored first and second looks of
population seed 2026, phantoms 0 and 1, replayed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from models.curvature.cleaning import clean_tilts, neighbours_tilt_deg
from models.curvature.curves import find_curves
from models.curvature.vertebrae import VertebraTilt

FIXTURES = Path(__file__).parent / "fixtures"


def _tilt(d: dict) -> VertebraTilt:
    return VertebraTilt(d["x_mm"], d["y_mm"], d["tilt_deg"], d["score"], d["source"])


def _replay(name: str) -> tuple[list[VertebraTilt], list[int], list[float]]:
    """(measurements after cleaning, kept indices, the neighbours' tilts each second look was asked for)."""
    stored = json.loads((FIXTURES / name).read_text())
    measured = [_tilt(d) for d in stored["first_looks"]]
    asked: list[float] = []

    def second_look(first: VertebraTilt, expected: float) -> VertebraTilt:
        asked.append(expected)
        for look in stored["second_looks"]:
            if look["first_y_mm"] == pytest.approx(first.y_mm) and look["expected_deg"] == pytest.approx(expected):
                return _tilt(look)
        raise AssertionError(f"no stored second look at y={first.y_mm:.1f} mm around {expected:.2f} deg")

    keep = clean_tilts(measured, second_look, min_score=0.6, outlier_deg=8.0)
    return measured, keep, asked


def test_an_end_vertebra_off_its_neighbours_keeps_the_tilt_that_mirrors_best() -> None:
    measured, keep, asked = _replay("pop2026-0001-tilts.json")
    l3 = next(i for i, m in enumerate(measured) if m.y_mm == pytest.approx(46.96, abs=0.05))
    assert l3 in keep and measured[l3].tilt_deg == pytest.approx(35.48, abs=0.01)  # the 0.93 look, not the 0.83 one
    assert measured[l3].score == pytest.approx(0.927, abs=1e-3)
    assert any(e == pytest.approx(22.29, abs=0.01) for e in asked)  # it was looked at again, and the first won
    curves = find_curves(np.array([measured[i].tilt_deg for i in keep]))
    main = max(curves, key=lambda c: abs(c.angle_deg))
    # the phantom's T9-L3 is 63.67 deg; replacing L3's tilt by its second look made it 56.5
    assert main.angle_deg == pytest.approx(-63.2, abs=0.1)


def test_a_second_look_that_mirrors_better_still_replaces_the_first() -> None:
    measured, _, _ = _replay("pop2026-0001-tilts.json")
    caudal = measured[0]  # the tip below L5: the wide search took a -14.8 deg axis at symmetry 0.68
    assert caudal.tilt_deg == pytest.approx(3.53, abs=0.01) and caudal.score == pytest.approx(0.982, abs=1e-3)


def test_the_cranial_most_arch_is_not_dropped_for_its_second_look() -> None:
    measured, keep, _ = _replay("pop2026-0000-tilts.json")
    top = max(range(len(measured)), key=lambda i: measured[i].y_mm)
    assert top in keep and measured[top].tilt_deg == pytest.approx(18.25, abs=0.01)  # its second look: 0.59
    tilts = np.array([measured[i].tilt_deg for i in keep])
    assert [round(c.angle_deg, 1) for c in find_curves(tilts)] == [-23.8, 46.0, -9.5]


def test_untrusted_symmetry_is_dropped_and_the_neighbours_value_interpolates() -> None:
    measured = [
        VertebraTilt(0.0, 25.0 * k, t, s, "arch") for k, (t, s) in enumerate([(0, 0.9), (5, 0.5), (10, 0.9), (15, 0.9)])
    ]
    keep = clean_tilts(
        measured, lambda m, e: VertebraTilt(m.x_mm, m.y_mm, e, 0.0, m.source), min_score=0.6, outlier_deg=8.0
    )
    assert keep == [0, 2, 3]
    y, t = np.array([0.0, 25.0, 50.0]), np.array([0.0, 30.0, 10.0])
    assert neighbours_tilt_deg(y, t, 1) == pytest.approx(5.0)
    assert neighbours_tilt_deg(y, t, 2) == pytest.approx(30.0)  # both nearest below: the nearer one's


@pytest.mark.xfail(strict=True, reason="known: a poorly mirroring first look whose second look mirrors worse stays")
def test_a_spike_of_poor_symmetry_does_not_make_curves_of_its_own() -> None:
    # population seed 2026, phantom 11 (T7-L1 36.2 deg): the arch at y 104.7 mm reads +0.8 deg at symmetry 0.73
    # between -15.9 and -4.5 deg (true L1/L2 tilts about -18 and -16); its second look (-4.1 deg) mirrors at 0.70, so
    # the first stays and the zig-zag finds two short curves of 10.8 and 16.7 deg around it
    measured, keep, _ = _replay("pop2026-0011-tilts.json")
    curves = find_curves(np.array([measured[i].tilt_deg for i in keep]))
    assert len(curves) == 3  # T1-T7, T7-L1, L1-L5
