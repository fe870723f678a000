"""The simulated patient population for `sonospine eval population`: a documented, seeded sampler of phantom specs.

Every phantom covers T1–L5. Phantom *i* of a population with seed *S* is drawn from its own stream
``numpy.random.default_rng([S, i])``, so a phantom does not depend on how many were drawn before it, and a larger
run extends a smaller one with the same seed (phantoms 0..N−1 are the same).

**Curve pattern** (shares after the Lenke-type distributions of adolescent idiopathic scoliosis cohorts, where
single thoracic curves are the most common, then double and thoracolumbar/lumbar ones):

| pattern | share | curves |
|---|---|---|
| ``single`` | 50 % | one curve: thoracic (apex T6–T10, 70 %; convex right 80 %) or lumbar (apex L1–L3, 30 %; |
| | | convex left 80 %) |
| ``double`` | 30 % | a thoracic curve (upper end T3–T6, shared end T10–T12) and a lumbar one below it (to L3–L4), |
| | | opposite sides; the second 0.6–1.0 × the first |
| ``thoracolumbar`` | 20 % | one curve from T6–T9 to L2–L4 (apex about T11–L1; convex right 50 %) |

**Severity**: the main curve's Cobb angle uniform in 5°–70° (every severity band equally well sampled, not the
clinic's mild-heavy mix); the second curve of a double pattern 0.6–1.0 × it, at least 5°. Apical axial rotation
0.2 × |Cobb| × U(0.6, 1.4) (Nash–Moe grades grow with the curve), at most 45°.

**Body**: BMI uniform 16–40 kg/m²; soft-tissue depth over the spinous processes follows it,
10 + 30·(BMI − 16)/24 mm ± N(0, 4 mm), clipped to 10–40 mm; kyphosis 20°–45°, lordosis 25°–50°, vertebra size
× U(0.9, 1.1). Physiology is left at the phantom model's defaults: breathing *on*; ribs and the sacrum *off*
(``models.phantom.spec``: with them the curvature measurement misses its bounds), so the levels are named by
counting the processes found, not from the twelfth rib and the sacrum (``models.curvature.anchors``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.evaluation.errors import PopulationRequestError

PATTERNS: tuple[tuple[str, float], ...] = (("single", 0.5), ("double", 0.3), ("thoracolumbar", 0.2))
COBB_RANGE_DEG = (5.0, 70.0)
BMI_RANGE = (16.0, 40.0)
TISSUE_RANGE_MM = (10.0, 40.0)
MAX_COUNT = 100_000

THORACIC = [f"T{i}" for i in range(1, 13)]
LUMBAR = [f"L{i}" for i in range(1, 6)]
LEVELS = THORACIC + LUMBAR


@dataclass(frozen=True)
class PopulationPhantom:
    """One member of the population: its index, pattern and ``sonospine.phantom/1`` spec (a dict)."""

    index: int
    pattern: str
    spec: dict[str, Any]

    @property
    def name(self) -> str:
        return str(self.spec["name"])


def _level(i: int) -> str:
    return LEVELS[int(np.clip(i, 0, len(LEVELS) - 1))]


def _index(name: str) -> int:
    return LEVELS.index(name)


def _rotation(cobb_deg: float, rng: np.random.Generator) -> float:
    return round(min(45.0, 0.2 * abs(cobb_deg) * rng.uniform(0.6, 1.4)), 2)


def _curve(upper: int, lower: int, cobb_deg: float, rng: np.random.Generator) -> dict[str, Any]:
    return {
        "upper": _level(upper),
        "lower": _level(lower),
        "cobb_deg": round(cobb_deg, 2),
        "apex_rotation_deg": _rotation(cobb_deg, rng),
    }


def _side(rng: np.random.Generator, p_right: float) -> float:
    return 1.0 if rng.random() < p_right else -1.0


def _curves(pattern: str, rng: np.random.Generator) -> list[dict[str, Any]]:
    cobb = float(rng.uniform(*COBB_RANGE_DEG))
    if pattern == "single":
        if rng.random() < 0.7:  # thoracic: apex T6–T10, 3–4 levels either side
            apex = _index(f"T{rng.integers(6, 11)}")
            up, low = apex - int(rng.integers(3, 5)), apex + int(rng.integers(3, 5))
            return [_curve(max(up, 1), min(low, _index("L2")), _side(rng, 0.8) * cobb, rng)]
        apex = _index(f"L{rng.integers(1, 4)}")  # lumbar: apex L1–L3
        up, low = apex - int(rng.integers(3, 5)), apex + int(rng.integers(2, 4))
        return [_curve(up, min(low, _index("L5")), _side(rng, 0.2) * cobb, rng)]
    if pattern == "double":
        up = _index(f"T{rng.integers(3, 7)}")
        shared = _index(f"T{rng.integers(10, 13)}")
        low = _index(f"L{rng.integers(3, 5)}")
        side = _side(rng, 0.8)
        second = max(COBB_RANGE_DEG[0], cobb * float(rng.uniform(0.6, 1.0)))
        return [_curve(up, shared, side * cobb, rng), _curve(shared, low, -side * second, rng)]
    if pattern == "thoracolumbar":
        up = _index(f"T{rng.integers(6, 10)}")
        low = _index(f"L{rng.integers(2, 5)}")
        return [_curve(up, low, _side(rng, 0.5) * cobb, rng)]
    raise PopulationRequestError(f"pattern={pattern!r} is not known; allowed: {', '.join(p for p, _ in PATTERNS)}")


def sample_phantom(seed: int, index: int) -> PopulationPhantom:
    """Phantom ``index`` of the population with ``seed`` (see the module docstring for the distributions)."""
    rng = np.random.default_rng([seed, index])
    names, shares = zip(*PATTERNS, strict=True)
    pattern = str(rng.choice(names, p=np.array(shares)))
    curves = _curves(pattern, rng)
    bmi = float(rng.uniform(*BMI_RANGE))
    tissue = 10.0 + 30.0 * (bmi - BMI_RANGE[0]) / (BMI_RANGE[1] - BMI_RANGE[0]) + float(rng.normal(0.0, 4.0))
    spec = {
        "schema": "sonospine.phantom/1",
        "name": f"pop{seed}-{index:04d}-{pattern}",
        "levels": {"from": "T1", "to": "L5"},
        "curves": curves,
        "tissue_depth_mm": round(float(np.clip(tissue, *TISSUE_RANGE_MM)), 1),
        "bmi": round(bmi, 1),
        "seed": int(rng.integers(0, 2**31 - 1)),
        "kyphosis_deg": round(float(rng.uniform(20.0, 45.0)), 1),
        "lordosis_deg": round(float(rng.uniform(25.0, 50.0)), 1),
        "vertebra_scale": round(float(rng.uniform(0.9, 1.1)), 3),
    }
    return PopulationPhantom(index, pattern, spec)


def check_request(count: object, seed: object) -> tuple[int, int]:
    """Validate a population request: ``count`` in 1..100,000 and ``seed`` a non-negative integer."""
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_COUNT:
        raise PopulationRequestError(f"count={count!r} is not allowed; the population needs 1–{MAX_COUNT} phantoms")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise PopulationRequestError(f"seed={seed!r} is not allowed; the seed must be an integer >= 0")
    return count, seed


def sample_population(count: int, seed: int) -> list[PopulationPhantom]:
    """The first ``count`` phantoms of the population with ``seed``; every spec is valid ``sonospine.phantom/1``."""
    count, seed = check_request(count, seed)
    return [sample_phantom(seed, i) for i in range(count)]
