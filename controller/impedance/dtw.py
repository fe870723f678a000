"""Dynamic time warping of demonstrations of unequal duration, and resampling to N points.

The paper (Sec. IV-B): "in the case of inconsistent demonstration duration, we simply employ some algorithms
for aligning temporal sequences such as dynamic time warping". Here DTW runs on standardised features (each
column scaled by its spread over both sequences) with the symmetric step pattern (1,1), (1,0), (0,1).

Each row of the cumulative-cost matrix is computed with numpy in one pass: the in-row recurrence
D[i, j] = min(t_j, c_ij + D[i, j−1]) unrolls to D[i, :] = C + cummin(t − C) with C = cumsum(c_i), so the
cost is O(n·m) with n Python iterations instead of n·m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.impedance.errors import DemonstrationError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True)
class WarpPath:
    """An optimal alignment: pairs (reference index, query index), monotone, from (0, 0) to (n−1, m−1)."""

    ref_index: IntArray  # (L,)
    query_index: IntArray  # (L,)
    cost: float  # total Euclidean cost along the path (standardised units)

    def query_time_at_reference(self, query_time_s: FloatArray, n_ref: int) -> FloatArray:
        """(n_ref,) [s]: for each reference sample, the mean time of the query samples matched to it."""
        sums = np.bincount(self.ref_index, weights=query_time_s[self.query_index], minlength=n_ref)
        counts = np.bincount(self.ref_index, minlength=n_ref)
        return sums / counts


def _standardise(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    both = np.vstack([a, b])
    scale = both.std(axis=0)
    scale[scale == 0.0] = 1.0
    centre = both.mean(axis=0)
    return (a - centre) / scale, (b - centre) / scale


def cumulative_cost(cost: FloatArray) -> FloatArray:
    """(n, m) local costs -> (n, m) cumulative DTW costs with the symmetric step pattern."""
    n, m = cost.shape
    D = np.empty((n, m))
    D[0] = np.cumsum(cost[0])
    for i in range(1, n):
        prev = D[i - 1]
        through = cost[i].copy()
        through[0] += prev[0]
        through[1:] += np.minimum(prev[:-1], prev[1:])
        C = np.cumsum(cost[i])
        D[i] = C + np.minimum.accumulate(through - C)
    return D


def _backtrack(D: FloatArray) -> tuple[IntArray, IntArray]:
    i, j = D.shape[0] - 1, D.shape[1] - 1
    ref, query = [i], [j]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            step = int(np.argmin((D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])))
            i, j = (i - 1, j - 1) if step == 0 else (i - 1, j) if step == 1 else (i, j - 1)
        ref.append(i)
        query.append(j)
    return np.array(ref[::-1], dtype=np.intp), np.array(query[::-1], dtype=np.intp)


def dtw(reference: FloatArray, query: FloatArray, standardise: bool = True) -> WarpPath:
    """Align ``query`` (m, f) to ``reference`` (n, f); returns the optimal path.

    ``standardise`` scales each feature column by its spread over both sequences (for features of mixed
    units); pass False when the features share a unit and their relative sizes matter (positions in metres).
    """
    reference = np.asarray(reference, dtype=np.float64)
    query = np.asarray(query, dtype=np.float64)
    if reference.ndim == 1:
        reference, query = reference[:, None], query[:, None]
    if reference.shape[1] != query.shape[1]:
        raise DemonstrationError(
            f"DTW features must have the same width; reference has {reference.shape[1]}, query {query.shape[1]}"
        )
    if min(len(reference), len(query)) < 2:
        raise DemonstrationError(f"DTW needs at least 2 samples per sequence; got {len(reference)} and {len(query)}")
    a, b = _standardise(reference, query) if standardise else (reference, query)
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    D = cumulative_cost(cost)
    ref_index, query_index = _backtrack(D)
    return WarpPath(ref_index=ref_index, query_index=query_index, cost=float(D[-1, -1]))


def resample_uniform(time_s: FloatArray, values: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    """Linear resampling of ``values`` (T, ...) given at ``time_s`` (T,) onto n uniform times over its span."""
    if n < 2:
        raise DemonstrationError(f"resampling needs n ≥ 2 points; got n={n}")
    t_new = np.linspace(time_s[0], time_s[-1], n)
    flat = values.reshape(len(time_s), -1)
    out = np.column_stack([np.interp(t_new, time_s, column) for column in flat.T])
    return t_new, out.reshape(n, *values.shape[1:])
