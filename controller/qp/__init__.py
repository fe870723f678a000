"""Inner loop (9)–(13): build the inverse-dynamics QP from the model and v*, then solve it with a named solver."""

from controller.qp.builder import InverseDynamicsQp
from controller.qp.contact import ContactModel
from controller.qp.problem import QpProblem
from controller.qp.solution import QpSolution, SolveStatus
from controller.qp.solvers import SOLVERS, QpSolver, make_solver

__all__ = [
    "SOLVERS",
    "ContactModel",
    "InverseDynamicsQp",
    "QpProblem",
    "QpSolution",
    "QpSolver",
    "SolveStatus",
    "make_solver",
]
