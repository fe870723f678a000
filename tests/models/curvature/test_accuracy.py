"""The issue's accuracy targets on the evaluation set (single and double curves, Cobb 10–45°, tissue 10–35 mm),
detections = the simulator's truth with realistic errors, at the reduced sampling of conftest.REDUCED."""

import numpy as np

from models.curvature.evaluation import summarise
from tests.models.curvature.conftest import Evaluated


def _table(evaluated: list[Evaluated]) -> str:
    rows = [
        f"{e.phantom}: {e.upper}-{e.lower} cobb {e.cobb_true_deg:+.1f} err {e.cobb_error_deg:+.1f}, "
        f"spa {e.spa_true_deg:+.1f} err {e.spa_error_deg:+.1f}"
        for item in evaluated
        for e in item.errors
    ]
    return "\n".join(rows)


def test_every_true_curve_is_found_with_its_convexity(evaluated: list[Evaluated]) -> None:
    for item in evaluated:
        for e in item.errors:
            assert e.measured is not None, f"{e.phantom}: no measured curve for {e.upper}-{e.lower}"
            assert e.measured.convex == ("right" if e.cobb_true_deg > 0 else "left")


def test_spa_error_is_at_most_3_deg_on_average(evaluated: list[Evaluated]) -> None:
    summary = summarise([e for item in evaluated for e in item.errors])
    assert summary.spa_mean_abs_deg <= 3.0, _table(evaluated)


def test_cobb_estimate_error_is_at_most_4_deg_on_average(evaluated: list[Evaluated]) -> None:
    summary = summarise([e for item in evaluated for e in item.errors])
    assert summary.cobb_mean_abs_deg <= 4.0, _table(evaluated)


def test_spa_error_is_at_most_5_deg_on_every_curve(evaluated: list[Evaluated]) -> None:
    summary = summarise([e for item in evaluated for e in item.errors])
    assert summary.spa_max_abs_deg <= 5.0, _table(evaluated)


def test_levels_are_named_by_counting_spinous_processes(evaluated: list[Evaluated]) -> None:
    named = [item.result.levels_identified for item in evaluated]
    assert sum(named) >= len(named) - 1
    for item in evaluated:
        if item.result.levels_identified:
            assert len(item.result.tips) == 17
            ends = [name for c in item.result.curves for name in (c.levels or [])]
            assert all(name in {lv.name for lv in item.phantom.truth.levels} for name in ends)


def test_curves_are_reported_top_to_bottom(evaluated: list[Evaluated]) -> None:
    for item in evaluated:
        uppers = [c.upper_mm for c in item.result.curves]
        assert uppers == sorted(uppers, reverse=True)
        assert all(c.upper_mm > c.lower_mm for c in item.result.curves)
        assert np.isfinite([c.spa_deg for c in item.result.curves]).all()
