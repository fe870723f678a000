"""Solver registry: dense solvers through their native APIs with warm start, and the paper's qpsolvers path.

``daqp`` (dual active set, warm-started from the previous solution) is the default: on the ~9-variable problem it
is the fastest of the candidates measured by ``sonospine bench qp`` while agreeing with the others to 1e-8.
``osqp`` goes through ``qpsolvers.solve_qp`` exactly as the paper did and is kept for comparison.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from controller.errors import UnknownChoice
from controller.qp.problem import QpProblem
from controller.qp.solution import QpSolution, SolveStatus
from controller.types import FloatArray


class QpSolver(abc.ABC):
    name: str = ""

    @abc.abstractmethod
    def solve(self, problem: QpProblem) -> QpSolution:
        """Solve ``problem``; never raises for solver failure (the status says it)."""

    def reset(self) -> None:  # noqa: B027 - solvers without a warm start have nothing to forget
        """Forget the warm start (e.g. when the contact mode changes the problem's size)."""

    def _result(self, u: FloatArray, status: SolveStatus, iterations: int, t0: float) -> QpSolution:
        return QpSolution(
            u=u, status=status, iterations=iterations, solve_time_us=(time.perf_counter() - t0) * 1e6, solver=self.name
        )

    def _non_finite(self, problem: QpProblem, t0: float) -> QpSolution:
        return self._result(np.full(problem.nu, np.nan), SolveStatus.NON_FINITE_INPUT, 0, t0)


class DaqpSolver(QpSolver):
    """daqp's persistent workspace (``daqp.Model``: set up once, updated and re-solved every tick, no heap
    allocation while solving, warm-started from the previous active set) on the problem's packed arrays;
    ``sense`` marks E's rows as equalities."""

    name = "daqp"
    _STATUS: ClassVar[dict[int, SolveStatus]] = {
        1: SolveStatus.OPTIMAL,
        2: SolveStatus.OPTIMAL,  # optimal, soft constraints relaxed (none are soft here)
        -1: SolveStatus.INFEASIBLE,
        -3: SolveStatus.ITERATION_LIMIT,
    }

    def __init__(self) -> None:
        import daqp

        self._daqp = daqp
        self._model: Any = None
        self._problem: QpProblem | None = None

    def reset(self) -> None:
        self._model = None
        self._problem = None

    def _setup(self, problem: QpProblem) -> int:
        """Set the workspace up for this problem; returns daqp's exit flag (< 0: the data is infeasible)."""
        self._sense = np.zeros(problem.upper.size, dtype=np.intc)
        self._sense[problem.nu + problem.n_in :] = 5  # equality rows
        self._model = self._daqp.Model()
        flag, _ = self._model.setup(
            problem.H, problem.g, problem.constraints, problem.upper, problem.lower, self._sense
        )
        self._problem = problem if flag >= 0 else None
        return int(flag)

    def solve(self, problem: QpProblem) -> QpSolution:
        t0 = time.perf_counter()
        if not problem.is_finite():
            return self._non_finite(problem, t0)
        if problem.constraints.shape[0] == 0:  # free motion: daqp's workspace wants at least one row
            x, _, flag, info = self._daqp.solve(problem.H, problem.g, problem.constraints, problem.upper, problem.lower)
            return self._finish(x, int(flag), int(info["iterations"]), t0)
        if self._problem is not problem:
            flag = self._setup(problem)
        else:
            flag = int(
                self._model.update(
                    H=problem.H, f=problem.g, A=problem.constraints, bupper=problem.upper, blower=problem.lower
                )
            )
        if flag < 0:
            self.reset()
            return self._result(np.full(problem.nu, np.nan), self._STATUS.get(flag, SolveStatus.UNKNOWN), 0, t0)
        x, _, flag, info = self._model.solve()
        if flag < 0:
            self.reset()
        return self._finish(x, flag, info["iterations"], t0)

    def _finish(self, x: FloatArray, flag: int, iterations: int, t0: float) -> QpSolution:
        status = self._STATUS.get(flag, SolveStatus.NUMERICAL_ERROR)
        return QpSolution(x, status, iterations, (time.perf_counter() - t0) * 1e6, self.name)


class ProxsuiteSolver(QpSolver):
    """proxsuite's dense ProxQP with box constraints, warm-started with the previous result."""

    name = "proxsuite"

    def __init__(self) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self._qp: Any = None
        self._shape: tuple[int, int, int] | None = None

    def reset(self) -> None:
        self._qp = None

    def solve(self, problem: QpProblem) -> QpSolution:
        t0 = time.perf_counter()
        if not problem.is_finite():
            return self._non_finite(problem, t0)
        shape = (problem.nu, problem.n_eq, problem.n_in)
        lower = np.full(problem.n_in, -1e20)
        if self._qp is None or self._shape != shape:
            qp = self._proxqp.dense.QP(*shape, True)
            qp.settings.eps_abs = 1e-9
            qp.settings.verbose = False
            qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(problem.H, problem.g, problem.E, problem.e, problem.G, lower, problem.h, problem.lb, problem.ub)
            self._qp, self._shape = qp, shape
        else:
            qp = self._qp
            qp.update(problem.H, problem.g, problem.E, problem.e, problem.G, lower, problem.h, problem.lb, problem.ub)
        qp.solve()
        info = qp.results.info
        ok = info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        status = SolveStatus.OPTIMAL if ok else SolveStatus.NUMERICAL_ERROR
        if info.status == self._proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED:
            status = SolveStatus.ITERATION_LIMIT
        elif info.status in (
            self._proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE,
            self._proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE,
        ):
            status = SolveStatus.INFEASIBLE
        u = np.array(qp.results.x)
        return self._result(u, status, int(info.iter), t0)


class QuadprogSolver(QpSolver):
    """quadprog (Goldfarb–Idnani, dense, no warm start): bounds become inequality rows."""

    name = "quadprog"

    def __init__(self) -> None:
        import quadprog

        self._solve = quadprog.solve_qp

    def solve(self, problem: QpProblem) -> QpSolution:
        t0 = time.perf_counter()
        if not problem.is_finite():
            return self._non_finite(problem, t0)
        eye = np.eye(problem.nu)
        finite_ub, finite_lb = np.isfinite(problem.ub), np.isfinite(problem.lb)
        # quadprog: min ½xᵀGx − aᵀx  s.t.  Cᵀx >= b, the first meq rows as equalities.
        C = np.vstack([problem.E, -problem.G, -eye[finite_ub], eye[finite_lb]]).T
        b = np.concatenate([problem.e, -problem.h, -problem.ub[finite_ub], problem.lb[finite_lb]])
        try:
            x, *_, iterations, _, _ = self._solve(problem.H, -problem.g, C, b, problem.n_eq)
        except ValueError as error:
            status = SolveStatus.INFEASIBLE if "constraints are inconsistent" in str(error) else SolveStatus.UNKNOWN
            return self._result(np.full(problem.nu, np.nan), status, 0, t0)
        return self._result(np.asarray(x), SolveStatus.OPTIMAL, int(iterations[0]), t0)


class QpsolversSolver(QpSolver):
    """Any backend through ``qpsolvers.solve_qp`` (the paper's path when ``backend="osqp"``)."""

    def __init__(self, backend: str = "osqp") -> None:
        import qpsolvers

        self._solve_qp = qpsolvers.solve_qp
        self.backend = backend
        self.name = backend if backend == "osqp" else f"qpsolvers:{backend}"

    def solve(self, problem: QpProblem) -> QpSolution:
        t0 = time.perf_counter()
        if not problem.is_finite():
            return self._non_finite(problem, t0)
        kwargs: dict[str, Any] = {}
        if self.backend == "osqp":
            kwargs = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polishing": True}
        x = self._solve_qp(
            problem.H,
            problem.g,
            problem.G,
            problem.h,
            problem.E,
            problem.e,
            problem.lb,
            problem.ub,
            solver=self.backend,
            **kwargs,
        )
        if x is None:
            return self._result(np.full(problem.nu, np.nan), SolveStatus.INFEASIBLE, 0, t0)
        return self._result(np.asarray(x, dtype=float), SolveStatus.OPTIMAL, 0, t0)


SOLVERS: dict[str, Callable[[], QpSolver]] = {
    "daqp": DaqpSolver,
    "proxsuite": ProxsuiteSolver,
    "quadprog": QuadprogSolver,
    "osqp": lambda: QpsolversSolver("osqp"),
}


def make_solver(name: str) -> QpSolver:
    try:
        return SOLVERS[name]()
    except KeyError:
        raise UnknownChoice("solver", name, allowed=tuple(SOLVERS)) from None
