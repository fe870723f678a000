"""Where each quantity lives in the outer loop's flat float64 buffers.

The compiled outer loop (``controller.tasks.outer_loop``) takes a handful of flat arrays instead of one argument per
reference, gain and output: numba unboxes every argument on every call (~0.14 µs an array), which for 41 arguments
was ~5 µs of a 50 µs tick. Python code reads the same memory through named views (``References.p_m``,
``PositionTask.K_P``), so nothing is gathered or copied per tick. Matrices are stored row-major.

* ``REFERENCES``: ``References.buffer``, the desired values ζ^d of one tick.
* ``GAINS``: the controller's gain buffer; each task holds a view of its own block.
* ``CONTACT``: the contact model's constant terms (μ, the probe-axis normal, B_u of the free linear directions).
* ``CONTEXT``: what the tick derives before the tasks run (the tip twist, the friction model, U = R B_u).

The force task's state is one (3, n_c) array too, rows ``COMMAND``, ``MEASURED``, ``INTEGRAL`` of
``controller.tasks.force``.

tests/controller/tasks/test_layout.py checks that each layout tiles its buffer without gaps or overlaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ConfigError
from controller.types import FloatArray

N_JOINTS = 6  # the xArm 6; the posture references and the kernel's joint blocks have this many entries
MAX_CONTACT_DIRECTIONS = 3  # n_c of the face contact, the largest contact model


@dataclass(frozen=True)
class Block:
    """A named stretch of a flat buffer: ``shape`` entries from ``offset``, row-major."""

    offset: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def stop(self) -> int:
        return self.offset + self.size

    def of(self, buffer: FloatArray) -> FloatArray:
        """The view of this block in ``buffer`` (no copy: writing to it writes the buffer)."""
        return buffer[self.offset : self.stop].reshape(self.shape)


@dataclass(frozen=True)
class ReferenceLayout:
    q_rad: Block = Block(0, (N_JOINTS,))
    dq_rad_s: Block = Block(6, (N_JOINTS,))
    ddq_rad_s2: Block = Block(12, (N_JOINTS,))
    p_m: Block = Block(18, (3,))
    dp_m_s: Block = Block(21, (3,))
    ddp_m_s2: Block = Block(24, (3,))
    R: Block = Block(27, (3, 3))
    omega_rad_s: Block = Block(36, (3,))
    domega_rad_s2: Block = Block(39, (3,))
    sliding_dir_world: Block = Block(42, (3,))
    contact_normal_world: Block = Block(45, (3,))
    # Room for the largest contact; ``force_count`` says how many entries are the reference (n_c of its contact).
    force_n: Block = Block(48, (MAX_CONTACT_DIRECTIONS,))
    force_count: Block = Block(51, (1,))
    size: int = 52


@dataclass(frozen=True)
class GainLayout:
    posture: Block = Block(0, (2,))  # [K_P [1/s²], K_D [1/s]], scalar joint gains
    position: Block = Block(2, (2, 3, 3))  # [K_P [1/s²], K_D [1/s]]
    orientation: Block = Block(20, (2, 3, 3))  # [K_R^P [1/s²], K_R^D [1/s]]
    force: Block = Block(38, (3,))  # [K_P [N/N], K_I [1/s], anti-windup limit of |K_I ∫e| [N]]
    size: int = 41


@dataclass(frozen=True)
class ContactLayout:
    """The contact buffer is ``4 + 3 k`` long for k free linear directions; ``B_u_linear`` fills the rest."""

    friction_mu: Block = Block(0, (1,))
    probe_normal: Block = Block(1, (3,))  # B_c[:3, 0] of the contact model (frame E), used when no normal is known
    B_u_linear_offset: int = 4  # then (3, k), frame E

    def size(self, k: int) -> int:
        return self.B_u_linear_offset + 3 * k


@dataclass(frozen=True)
class ContextLayout:
    """The context buffer is ``9 + 3 k`` long for k free linear directions; ``U_world`` fills the rest."""

    twist_world: Block = Block(0, (6,))  # J q̇, world axes
    friction_per_n: Block = Block(6, (3,))  # f_u of (4a) per newton of normal force, frame E
    U_world_offset: int = 9  # then (3, k): the free linear directions in world axes

    def size(self, k: int) -> int:
        return self.U_world_offset + 3 * k


REFERENCES = ReferenceLayout()
GAINS = GainLayout()
CONTACT = ContactLayout()
CONTEXT = ContextLayout()


def own_view(block: Block, view: FloatArray | None, owner: str) -> FloatArray:
    """``view`` (a block of a shared buffer) after checking its shape, or a new zeroed array for a task on its own."""
    if view is None:
        return np.zeros(block.shape)
    if view.shape != block.shape or view.dtype != np.float64:
        raise ConfigError(
            f"{owner} gains have shape {view.shape} and dtype {view.dtype}; they must be a float64 view of shape "
            f"{block.shape}"
        )
    return view
