"""The inner-loop QP in one standard form that every solver adapter reads:

    minimise   ½ uᵀ H u + gᵀ u
    subject to lb <= u <= ub,   G u <= h,   E u = e

with u = [τ; f_c] (n + n_c,) [N·m | N, N·m]. Storage is packed the way daqp's native API takes it — one
constraint matrix [G; E] and bound vectors [u-bounds, G-rows, E-rows] — and the named fields are views into it,
so the fast path hands the arrays over without copying. The builder overwrites them every tick.
"""

from __future__ import annotations

import math

import numpy as np

from controller.robots.base import FloatArray

NO_LOWER_BOUND = -1e30  # daqp's "minus infinity" for one-sided rows


class QpProblem:
    def __init__(self, nu: int, n_in: int, n_eq: int) -> None:
        self.nu, self.n_in, self.n_eq = nu, n_in, n_eq
        self.H: FloatArray = np.zeros((nu, nu))
        self.g: FloatArray = np.zeros(nu)
        self.constraints: FloatArray = np.zeros((n_in + n_eq, nu))  # [G; E]
        self.upper: FloatArray = np.zeros(nu + n_in + n_eq)  # [ub, h, e]
        self.lower: FloatArray = np.zeros(nu + n_in + n_eq)  # [lb, -inf, e]
        self.upper[:nu] = np.inf
        self.lower[:nu] = -np.inf
        self.lower[nu : nu + n_in] = NO_LOWER_BOUND
        self.G = self.constraints[:n_in]
        self.E = self.constraints[n_in:]
        self.ub = self.upper[:nu]
        self.lb = self.lower[:nu]
        self.h = self.upper[nu : nu + n_in]
        self.e = self.upper[nu + n_in :]
        self._e_lower = self.lower[nu + n_in :]

    def equalities_written(self) -> None:
        """Mirror e into the lower bound of the equality rows (call after writing ``e``)."""
        self._e_lower[:] = self.e

    def is_finite(self) -> bool:
        """Whether H, g and the equality rows are free of NaN/inf (every model and sensor term flows into them)."""
        # One reduction per array: a NaN or inf anywhere makes the sum non-finite.
        return math.isfinite(self.H.sum() + self.g.sum() + self.e.sum())
