"""Task base classes and the per-tick context they read.

A ``MotionTask`` is an acceleration-level task: its measured derivative is S q̈ + d (``jacobian``) and it asks for
v* (``virtual_input``). The QP builder turns every motion task into rows A_i = S_i X, b_i = S_i Γ + d_i, as in
(10). The contact-force task's rows select f_c directly. Tasks write into views of the controller's stacked
buffers and allocate nothing sizeable per tick: this is the 1 kHz hot path.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from controller.dynamics import DynamicsState
from controller.qp.contact import ContactModel
from controller.robots.base import Observation
from controller.tasks.references import References
from controller.types import FloatArray


@dataclass
class TickContext:
    """What the tasks read at one tick. One instance lives as long as a contact mode; fields are reassigned."""

    obs: Observation
    dyn: DynamicsState
    ref: References
    contact: ContactModel
    dt_s: float
    U_world: FloatArray = field(default_factory=lambda: np.zeros((3, 0)))  # (3, n_ul) free linear directions
    B_c: FloatArray = field(default_factory=lambda: np.zeros((6, 0)))  # (6, n_c) this tick's contact basis, frame E
    twist_world: FloatArray = field(default_factory=lambda: np.zeros(6))  # (6,) tip twist J q̇, world axes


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
    #: True when S and d never change (then they are written once, not every tick).
    jacobian_is_constant: bool = False

    @abc.abstractmethod
    def jacobian(self, ctx: TickContext, S_out: FloatArray, d_out: FloatArray) -> None:
        """Write S (dim, n) and d (dim,) such that the task's measured acceleration is S q̈ + d."""
