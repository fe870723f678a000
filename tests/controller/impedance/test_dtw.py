"""DTW recovers a known time warp; resampling keeps values and spans."""

from __future__ import annotations

import numpy as np

from controller.impedance.dtw import cumulative_cost, dtw, resample_uniform


def _brute_force_cumulative(cost: np.ndarray) -> np.ndarray:
    n, m = cost.shape
    D = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(m):
            best = 0.0 if i == j == 0 else np.inf
            if i > 0:
                best = min(best, D[i - 1, j])
            if j > 0:
                best = min(best, D[i, j - 1])
            if i > 0 and j > 0:
                best = min(best, D[i - 1, j - 1])
            D[i, j] = cost[i, j] + best
    return D


def test_vectorised_recurrence_equals_textbook_loop() -> None:
    rng = np.random.default_rng(3)
    cost = rng.uniform(0.0, 2.0, (23, 31))
    np.testing.assert_allclose(cumulative_cost(cost), _brute_force_cumulative(cost), rtol=1e-12)


def _signal(u: np.ndarray) -> np.ndarray:
    """A curve with distinct features along progress u ∈ [0, 1], like a probe path (lateral, height)."""
    return np.column_stack([np.sin(3 * np.pi * u) + 0.3 * u, np.cos(2 * np.pi * u) * (1 + u)])


def test_recovers_known_time_warp() -> None:
    rate_hz = 20.0
    t_ref = np.arange(0.0, 10.0 + 1e-9, 1 / rate_hz)  # 10 s reference demonstration
    t_query = np.arange(0.0, 13.0 + 1e-9, 1 / rate_hz)  # a slower one: 13 s, unevenly slow
    # Known warp: query time s shows the reference's progress u = w(s), monotone, w(0)=0, w(13)=1.
    s = t_query / t_query[-1]
    progress_query = s + 0.12 * np.sin(np.pi * s) * np.sin(2 * np.pi * s)
    assert np.all(np.diff(progress_query) > 0)
    path = dtw(_signal(t_ref / t_ref[-1]), _signal(progress_query))
    matched_time = path.query_time_at_reference(t_query, len(t_ref))
    # Ground truth: the query time whose progress equals the reference sample's progress.
    true_time = np.interp(t_ref / t_ref[-1], progress_query, t_query)
    error_s = np.abs(matched_time - true_time)
    assert np.max(error_s) < 2.0 / rate_hz  # within two samples everywhere
    assert np.median(error_s) < 0.5 / rate_hz
    assert path.ref_index[0] == path.query_index[0] == 0
    assert np.all(np.diff(path.ref_index) >= 0) and np.all(np.diff(path.query_index) >= 0)


def test_identical_sequences_align_on_the_diagonal() -> None:
    x = _signal(np.linspace(0, 1, 50))
    path = dtw(x, x)
    np.testing.assert_array_equal(path.ref_index, path.query_index)
    assert path.cost == 0.0


def test_resample_uniform_keeps_endpoints_and_linear_data() -> None:
    t = np.array([0.0, 0.4, 1.1, 2.0, 3.5])
    values = np.column_stack([2.0 * t + 1.0, -t])
    t_new, v_new = resample_uniform(t, values, 8)
    np.testing.assert_allclose(t_new, np.linspace(0.0, 3.5, 8))
    np.testing.assert_allclose(v_new, np.column_stack([2.0 * t_new + 1.0, -t_new]), atol=1e-12)
