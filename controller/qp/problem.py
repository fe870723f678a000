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

from controller.types import FloatArray

NO_LOWER_BOUND = -1e30  # daqp's "minus infinity" for one-sided rows


class QpProblem:
    def __init__(self, nu: int, n_in: int, n_eq: int) -> None:
        self.nu, self.n_in, self.n_eq = nu, n_in, n_eq
        self.H: FloatArray = np.zeros((nu, nu))
        self.g: FloatArray = np.zeros(nu)
        self.constraints: FloatArray = np.zeros((n_in + n_eq, nu))  # [G; E]
        self.upper: FloatArray = np.zeros(nu + n_in + n_eq)  # [ub, h, e]
        self.lower: FloatArray = np.zeros(nu + n_in + n_eq)  # [lb, -inf, unused]
        self.upper[:nu] = np.inf
        self.lower[:nu] = -np.inf
        self.lower[nu : nu + n_in] = NO_LOWER_BOUND
        self.G = self.constraints[:n_in]
        self.E = self.constraints[n_in:]
        self.ub = self.upper[:nu]
        self.lb = self.lower[:nu]
        self.h = self.upper[nu : nu + n_in]
        self.e = self.upper[nu + n_in :]
        # daqp reads only the upper bound of equality rows (sense 5); the lower entries stay unused.
        self.lower[nu + n_in :] = NO_LOWER_BOUND

    def is_finite(self) -> bool:
        """Whether g is free of NaN/inf. Every model and sensor term of the tick flows into g = AᵀW(b − v*)
        (A carries M⁻¹ and J, b and v* the state, the references and the F/T reading), so one check covers all."""
        return math.isfinite(float(self.g @ self.g))
