"""Agreement statistics against values computed independently (numpy formulas, statsmodels' ANOVA-free ICC)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.evaluation.errors import EvaluationError
from controller.evaluation.statistics import CurveRecord, agreement, markdown_table, summarise_population


def _icc_a1(measured: np.ndarray, true: np.ndarray) -> float:
    """McGraw & Wong's ICC(A,1) from the two-way ANOVA mean squares, written out by hand."""
    y = np.column_stack([measured, true])
    n, k = y.shape
    grand = y.mean()
    ms_rows = k * np.sum((y.mean(axis=1) - grand) ** 2) / (n - 1)
    ms_cols = n * np.sum((y.mean(axis=0) - grand) ** 2) / (k - 1)
    resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + grand
    ms_err = np.sum(resid**2) / ((n - 1) * (k - 1))
    return float((ms_rows - ms_err) / (ms_rows + (k - 1) * ms_err + k * (ms_cols - ms_err) / n))


def test_agreement_matches_the_textbook_formulas() -> None:
    rng = np.random.default_rng(3)
    true = rng.uniform(5, 70, 60)
    measured = true + 0.7 + rng.normal(0, 1.5, 60)
    a = agreement(list(measured), list(true))
    d = measured - true
    assert a.n == 60
    assert a.bias_deg == pytest.approx(np.mean(d)) and a.mad_deg == pytest.approx(np.mean(np.abs(d)))
    assert a.loa_low_deg == pytest.approx(np.mean(d) - 1.96 * np.std(d, ddof=1))
    assert a.loa_high_deg == pytest.approx(np.mean(d) + 1.96 * np.std(d, ddof=1))
    assert a.within_5_deg == pytest.approx(np.mean(np.abs(d) <= 5))
    assert a.icc == pytest.approx(_icc_a1(measured, true), abs=1e-9)
    assert a.icc_ci95 is not None and a.icc_ci95[0] - 0.005 <= a.icc <= a.icc_ci95[1] + 0.005  # CI to 2 decimals
    assert a.icc_ci95[0] < a.icc_ci95[1]
    assert a.loa_low_ci95_deg is not None and a.loa_low_ci95_deg[0] < a.loa_low_deg < a.loa_low_ci95_deg[1]
    assert a.pearson_r == pytest.approx(np.corrcoef(measured, true)[0, 1])


def test_a_constant_offset_lowers_the_absolute_agreement_icc() -> None:
    true = np.linspace(5, 70, 40)
    close = agreement(list(true + 0.1 * np.sin(true)), list(true))
    shifted = agreement(list(true + 8.0 + 0.1 * np.sin(true)), list(true))
    assert close.icc is not None and shifted.icc is not None
    assert close.icc > 0.999 and shifted.icc < close.icc - 0.02  # ICC(2,1) is absolute agreement, not correlation
    assert shifted.pearson_r == pytest.approx(close.pearson_r)


def test_missing_measurements_are_left_out_and_tiny_samples_give_none() -> None:
    a = agreement([10.0, None, 12.0], [11.0, 20.0, 12.0])
    assert a.n == 2 and a.icc is None and a.mad_deg == pytest.approx(0.5)
    assert agreement([None], [5.0]).n == 0
    with pytest.raises(EvaluationError, match="paired"):
        agreement([1.0], [1.0, 2.0])


def test_population_groups_count_missed_and_extra_curves() -> None:
    curves = [
        CurveRecord("a", "single", 30.0, 24.0, 29.0, 23.0),
        CurveRecord("b", "double", 40.0, 30.0, 41.0, 31.0),
        CurveRecord("b", "double", 8.0, 6.0, None, None, listed=False),  # a small compensatory curve missed
        CurveRecord("c", "double", 22.0, 15.0, None, None),  # a significant one missed
        CurveRecord("c", "double", 50.0, 38.0, 47.0, 36.0, 49.0, (45.0, 53.0)),
    ]
    summary = summarise_population(curves, {"a": 1, "b": 0, "c": 2}, failed=["c"])
    assert summary.overall.curves == 5 and summary.overall.phantoms == 3
    assert (summary.overall.missed_significant, summary.overall.missed_small) == (1, 1)
    assert summary.overall.extra_significant == 3
    by_type = {g.group: g for g in summary.by_type}
    assert by_type["single"].extra_significant == 1 and by_type["double"].extra_significant == 2
    bands = {g.group: g.curves for g in summary.by_severity}
    assert bands == {"< 10° (not scoliosis)": 1, "10–25° (mild)": 1, "25–45° (moderate)": 2, "> 45° (severe)": 1}
    assert summary.overall.interval_coverage == 1.0 and summary.phantoms_failed == ("c",)
    roles = {g.group: (g.curves, g.missed_small) for g in summary.by_role}
    assert roles == {"listed in the spec": (4, 0), "compensatory": (1, 1)}
    table = markdown_table(summary)
    assert table.count("\n") == 2 + 1 + 2 + 4 + 2 and "| all | 3 / 5 |" in table
    assert math.isclose(summary.overall.cobb_estimate.n, 3)
