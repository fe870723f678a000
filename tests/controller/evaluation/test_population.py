"""The population sampler: valid specs, the documented ranges and shares, and seeds that extend a run."""

from __future__ import annotations

import collections

import pytest

from controller.evaluation.errors import PopulationRequestError
from controller.evaluation.population import sample_phantom, sample_population
from models.phantom import parse_spec


def test_every_spec_is_valid_and_inside_the_documented_ranges() -> None:
    members = sample_population(300, seed=11)
    patterns = collections.Counter(m.pattern for m in members)
    for m in members:
        spec = parse_spec(m.spec)  # raises on any invalid spec
        assert 16.0 <= spec.bmi <= 40.0 and 10.0 <= spec.tissue_depth_mm <= 40.0
        assert 5.0 <= max(abs(c.cobb_deg) for c in spec.curves) <= 70.0
        assert len(spec.curves) == (2 if m.pattern == "double" else 1)
        if m.pattern == "double":
            first, second = spec.curves
            assert first.lower == second.upper and first.cobb_deg * second.cobb_deg < 0
    assert set(patterns) == {"single", "double", "thoracolumbar"}
    assert patterns["single"] > patterns["double"] > patterns["thoracolumbar"]  # 50 / 30 / 20 %
    severities = collections.Counter(
        min(3, int(max(abs(c["cobb_deg"]) for c in m.spec["curves"]) // 17.5)) for m in members
    )
    assert len(severities) == 4  # every severity band is sampled


def test_phantom_i_does_not_depend_on_the_count_and_seeds_differ() -> None:
    assert sample_population(5, seed=4)[3] == sample_phantom(4, 3) == sample_population(40, seed=4)[3]
    assert sample_phantom(4, 3).spec != sample_phantom(5, 3).spec
    assert len({m.name for m in sample_population(50, seed=4)}) == 50


@pytest.mark.parametrize(
    ("count", "seed", "field"), [(0, 1, "count"), (-3, 1, "count"), (2, -1, "seed"), (2, 1.5, "seed")]
)
def test_bad_requests_name_the_field(count: object, seed: object, field: str) -> None:
    with pytest.raises(PopulationRequestError, match=f"{field}="):
        sample_population(count, seed)  # type: ignore[arg-type]
