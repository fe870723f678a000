"""What a QP solve returns: the command, whether it can be trusted, and what it cost."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from controller.types import FloatArray


class SolveStatus(enum.Enum):
    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    ITERATION_LIMIT = "iteration_limit"
    NUMERICAL_ERROR = "numerical_error"
    NON_FINITE_INPUT = "non_finite_input"
    UNKNOWN = "unknown"

    @property
    def ok(self) -> bool:
        return self is SolveStatus.OPTIMAL


@dataclass(frozen=True, slots=True)
class QpSolution:
    u: FloatArray  # (n + n_c,) [N·m | N, N·m]
    status: SolveStatus
    iterations: int
    solve_time_us: float  # wall time of the solver call, including its Python adapter
    solver: str
