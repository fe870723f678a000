"""The inner-loop QP in one standard form that every solver adapter reads:

    minimise   ½ uᵀ H u + gᵀ u
    subject to lb <= u <= ub,   G u <= h,   E u = e

with u = [τ; f_c] (n + n_c,) [N·m | N, N·m]. Arrays are preallocated by the builder and overwritten every tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.robots.base import FloatArray


@dataclass
class QpProblem:
    H: FloatArray  # (nu, nu)
    g: FloatArray  # (nu,)
    lb: FloatArray  # (nu,)
    ub: FloatArray  # (nu,)
    G: FloatArray  # (n_in, nu)
    h: FloatArray  # (n_in,)
    E: FloatArray  # (n_eq, nu)
    e: FloatArray  # (n_eq,)

    @classmethod
    def zeros(cls, nu: int, n_in: int, n_eq: int) -> QpProblem:
        return cls(
            H=np.zeros((nu, nu)),
            g=np.zeros(nu),
            lb=np.full(nu, -np.inf),
            ub=np.full(nu, np.inf),
            G=np.zeros((n_in, nu)),
            h=np.zeros(n_in),
            E=np.zeros((n_eq, nu)),
            e=np.zeros(n_eq),
        )

    @property
    def nu(self) -> int:
        return int(self.H.shape[0])

    @property
    def n_in(self) -> int:
        return int(self.G.shape[0])

    @property
    def n_eq(self) -> int:
        return int(self.E.shape[0])

    def is_finite(self) -> bool:
        return bool(
            np.isfinite(self.H).all()
            and np.isfinite(self.g).all()
            and np.isfinite(self.E).all()
            and np.isfinite(self.e).all()
            and np.isfinite(self.G).all()
        )
