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
from controller.tasks.layout import Block, own_view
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


class PdTask(MotionTask):
    """A motion task driven by a (3, 3) K_P and K_D pair held in its block of the controller's gain buffer
    (``gains``, shape (2, 3, 3)): the position task (per metre) and the orientation task (per radian)."""

    def __init__(
        self,
        block: Block,
        kp_per_s2: float | FloatArray,
        kd_per_s: float | FloatArray,
        weight: float,
        gains: FloatArray | None = None,
    ) -> None:
        super().__init__(weight)
        self.gains = own_view(block, gains, self.name)  # (2, 3, 3): [K_P [1/s²], K_D [1/s]]
        self._K_P, self._K_D = self.gains[0], self.gains[1]  # views, made once: the task path reads them every tick
        self.K_P, self.K_D = as_gain_matrix(kp_per_s2), as_gain_matrix(kd_per_s)

    @property
    def K_P(self) -> FloatArray:
        """(3, 3) [1/s²], a view of ``gains``: change it in place or assign it (the values are copied)."""
        return self._K_P

    @K_P.setter
    def K_P(self, value: FloatArray) -> None:
        self._K_P[:] = value

    @property
    def K_D(self) -> FloatArray:
        """(3, 3) [1/s], a view of ``gains``."""
        return self._K_D

    @K_D.setter
    def K_D(self, value: FloatArray) -> None:
        self._K_D[:] = value

    def set_impedance(self, stiffness: FloatArray, damping: FloatArray, apparent_inertia: float) -> None:
        """Physical stiffness and damping (per metre or per radian) over the inertia the closed loop is given."""
        np.divide(stiffness, apparent_inertia, out=self.K_P)
        np.divide(damping, apparent_inertia, out=self.K_D)


def as_gain_matrix(gain: float | FloatArray) -> FloatArray:
    """A scalar gain becomes an isotropic (3, 3) matrix; a matrix is copied."""
    matrix = np.asarray(gain, dtype=float)
    return matrix * np.eye(3) if matrix.ndim == 0 else matrix.copy()
