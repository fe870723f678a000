"""The patient's motion: breathing on by default and seeded, sway, one sudden movement, and the spec's bounds."""

from __future__ import annotations

import copy
import json
from typing import Any

import numpy as np
import pytest

from models.errors import SpecError
from models.phantom import build_phantom, load_phantom, parse_spec
from models.phantom.motion import PatientMotion
from tests.models.phantom.conftest import BASE_SPEC


def _spec(**changes: Any) -> dict[str, Any]:
    spec = copy.deepcopy(BASE_SPEC)
    spec.update(changes)
    return spec


def _motion(**changes: Any) -> PatientMotion:
    return PatientMotion.from_spec(parse_spec(_spec(**changes)))


def test_a_phantom_breathes_unless_told_not_to() -> None:
    b = _motion().breathing
    assert b is not None and 2.0 <= b.amplitude_mm <= 6.0 and 12.0 <= b.rate_per_min <= 20.0
    assert _motion().breathing == b  # seeded: the same phantom breathes the same way
    others = {(m.amplitude_mm, m.rate_per_min) for m in (_motion(seed=s).breathing for s in range(8)) if m}
    assert len(others) == 8  # and phantoms differ
    assert _motion(breathing=None).is_still


def test_breathing_rises_and_falls_by_its_amplitude_at_its_rate() -> None:
    m = _motion(breathing={"amplitude_mm": 4.0, "rate_per_min": 15.0, "phase_deg": 90.0})
    t = np.arange(0.0, 12.5, 1e-3)
    z = np.array([m.displacement_mm(ti)[2] for ti in t])
    assert z.max() - z.min() == pytest.approx(4.0, abs=1e-3)
    assert np.allclose([m.displacement_mm(ti)[:2] for ti in t[::100]], 0.0)  # straight up and down
    rising = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    assert np.diff(t[rising]).mean() == pytest.approx(60.0 / 15.0, abs=2e-3)
    v = np.array([m.velocity_mm_s(ti)[2] for ti in t])
    assert np.allclose(np.gradient(z, t)[1:-1], v[1:-1], atol=1e-3)


def test_sudden_movement_and_sway() -> None:
    m = _motion(
        breathing=None,
        sudden_movement={"at_s": 5.0, "amplitude_mm": 8.0, "duration_s": 0.4},
        sway={"amplitude_mm": 3.0, "period_s": 40.0},
    )
    assert m.displacement_mm(4.99)[2] == 0.0
    assert m.displacement_mm(5.2)[2] == pytest.approx(4.0)
    assert m.displacement_mm(5.4)[2] == pytest.approx(8.0) and m.displacement_mm(60.0)[2] == pytest.approx(8.0)
    assert m.velocity_mm_s(5.2)[2] == pytest.approx(8.0 * np.pi / 0.8)  # the fastest moment: 31 mm/s
    assert m.velocity_mm_s(5.5)[2] == 0.0
    assert m.displacement_mm(10.0)[0] == pytest.approx(3.0)  # a quarter of the sway's period
    T = m.T_patient_moved(5.4)
    assert np.allclose(T[:3, :3], np.eye(3)) and np.allclose(T[:3, 3], m.displacement_m(5.4))


def test_old_specs_load_and_the_motion_is_in_truth_and_spec(tmp_path: Any) -> None:
    old = build_phantom(parse_spec(BASE_SPEC))  # no new fields: it breathes (ribs and pelvis are off by default)
    assert old.motion.breathing is not None and not old.ribs and not old.pelvis
    still = build_phantom(parse_spec(_spec(breathing=None, ribs={}, pelvis=True)))
    still.save(tmp_path / "still")
    assert json.loads((tmp_path / "still" / "spec.json").read_text())["breathing"] is None
    assert load_phantom(tmp_path / "still").motion.is_still  # "off" survives the round trip
    truth = json.loads(json.dumps(old.truth.to_json()))
    assert truth["motion"]["breathing"]["rate_per_min"] == pytest.approx(old.motion.breathing.rate_per_min, abs=1e-3)
    bones = json.loads(still.save(tmp_path / "b").joinpath("bones.json").read_text())["ellipsoids"]
    assert {"rib", "sacrum", "iliac_crest"} <= {b["part"] for b in bones}


@pytest.mark.parametrize(
    ("changes", "field", "allowed"),
    [
        ({"breathing": {"amplitude_mm": 25.0}}, "breathing.amplitude_mm", "0 <= amplitude_mm <= 20"),
        ({"breathing": {"rate_per_min": 70.0}}, "breathing.rate_per_min", "1 <= rate_per_min <= 60"),
        ({"breathing": {"amplitude_mm": -1.0}}, "breathing.amplitude_mm", "0 <= amplitude_mm <= 20"),
        (
            {"sudden_movement": {"at_s": 3.0, "amplitude_mm": 8.0, "duration_s": -0.4}},
            "sudden_movement.duration_s",
            "0 < duration_s <= 10",
        ),
        (
            {"sudden_movement": {"at_s": -1.0, "amplitude_mm": 8.0, "duration_s": 0.4}},
            "sudden_movement.at_s",
            "0 <= at_s",
        ),
        ({"sway": {"amplitude_mm": 3.0, "period_s": -5.0}}, "sway.period_s", "2 <= period_s <= 600"),
        ({"ribs": {"from": "L1"}}, "ribs.from", "T1..T12"),
        ({"ribs": {"to": "L2"}}, "ribs.to", "T1..T12"),
        ({"ribs": {"from": "T9", "to": "T3"}}, "ribs", "cranial"),
        ({"breathing": {"depth_mm": 3.0}}, "breathing.depth_mm", "Extra inputs"),
    ],
)
def test_impossible_physiology_is_refused_naming_field_value_and_range(
    changes: dict[str, Any], field: str, allowed: str
) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(_spec(**changes))
    message = str(info.value)
    assert f"'{field}'" in message and allowed in message


def test_ribs_outside_the_phantoms_levels_are_refused() -> None:
    with pytest.raises(SpecError, match=r"'ribs': ribs.from \(T1\) lies outside levels T5–L5"):
        parse_spec(_spec(levels={"from": "T5", "to": "L5"}, curves=[], ribs={"from": "T1"}))
