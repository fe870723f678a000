"""Task base classes and the per-tick context they read.

A ``MotionTask`` is an acceleration-level task: its measured derivative is S q̈ + d (``jacobian``) and it asks for
v* (``virtual_input``). The QP builder turns every motion task into rows A_i = S_i [M⁻¹, M⁻¹J_cᵀ],
b_i = S_i Γ + d_i, as in (10). The contact-force task's rows select f_c directly.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

from controller.dynamics import DynamicsState
from controller.qp.contact import ContactModel
from controller.robots.base import FloatArray, Observation
from controller.tasks.references import References


@dataclass
class TickContext:
    obs: Observation
    dyn: DynamicsState
    ref: References
    contact: ContactModel
    U_world: FloatArray  # (3, n_ul) the unconstrained linear directions of frame E, in world axes
    dt_s: float


class Task(abc.ABC):
    """One block of v* in (7) with its weight in W of (11a)."""

    name: str = "task"

    def __init__(self, weight: float) -> None:
        self.weight = float(weight)

    @abc.abstractmethod
    def dim(self, contact: ContactModel) -> int:
        """Rows of this task's block for the given contact model."""

    @abc.abstractmethod
    def virtual_input(self, ctx: TickContext, out: FloatArray) -> None:
        """Write this task's v* block into ``out`` (shape (dim,))."""

    def reset(self) -> None:  # noqa: B027 - stateless tasks have nothing to clear
        """Clear internal state (integrators) at a mode change."""


class MotionTask(Task):
    @abc.abstractmethod
    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        """Write S (dim, n) and d (dim,) such that the task's measured acceleration is S q̈ + d."""
