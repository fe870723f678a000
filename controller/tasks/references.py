"""The desired values ζ^d (and their derivatives) the outer loop tracks at one instant."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from controller.errors import ConfigError
from controller.tasks.layout import MAX_CONTACT_DIRECTIONS, REFERENCES
from controller.types import FloatArray

# The fixed-size fields, in the order of ``REFERENCES``; ``force_n`` is the one whose length varies (n_c).
_FIELDS = (
    "q_rad",
    "dq_rad_s",
    "ddq_rad_s2",
    "p_m",
    "dp_m_s",
    "ddp_m_s2",
    "R",
    "omega_rad_s",
    "domega_rad_s2",
    "sliding_dir_world",
    "contact_normal_world",
)


class _Field:
    """A fixed-size field of ``References``: reads the view of the buffer, assignment copies into it."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, ref: References, owner: type | None = None) -> FloatArray:
        return ref._views[self.name]

    def __set__(self, ref: References, value: ArrayLike) -> None:
        view = ref._views[self.name]
        array = np.asarray(value, dtype=float)
        if array.shape != view.shape:
            raise ConfigError(f"References.{self.name} has shape {array.shape}; it must be {view.shape}")
        view[:] = array


class References:
    """References at one control tick, world frame. Unset parts keep their defaults (hold still, no force).

    Every field is a view of one flat buffer (``buffer``, laid out by ``controller.tasks.layout.REFERENCES``), which
    the compiled outer loop reads as a whole. Fields are changed in place (``ref.p_m[:] = p``) or assigned
    (``ref.R = R``: the values are copied into the buffer, the view stays).

    q_rad, dq_rad_s, ddq_rad_s2: (6,) posture reference; p_m, dp_m_s, ddp_m_s2: (3,) tip position and derivatives;
    R: (3, 3) tip orientation R_world_tip; omega_rad_s, domega_rad_s2: (3,) world angular velocity and acceleration;
    force_n: (n_c,) desired f_c in the contact basis; sliding_dir_world: (3,) unit, or zero when not sliding;
    contact_normal_world: (3,) outward surface normal at the contact (unit), or zero: then the probe axis is taken.
    """

    __slots__ = ("_force_n", "_views", "buffer")

    def __init__(
        self,
        *,
        q_rad: ArrayLike | None = None,
        dq_rad_s: ArrayLike | None = None,
        ddq_rad_s2: ArrayLike | None = None,
        p_m: ArrayLike | None = None,
        dp_m_s: ArrayLike | None = None,
        ddp_m_s2: ArrayLike | None = None,
        R: ArrayLike | None = None,
        omega_rad_s: ArrayLike | None = None,
        domega_rad_s2: ArrayLike | None = None,
        force_n: ArrayLike | None = None,
        sliding_dir_world: ArrayLike | None = None,
        contact_normal_world: ArrayLike | None = None,
    ) -> None:
        self.buffer: FloatArray = np.zeros(REFERENCES.size)
        self._views: dict[str, FloatArray] = {name: getattr(REFERENCES, name).of(self.buffer) for name in _FIELDS}
        self._views["R"][:] = np.eye(3)
        self._force_n: FloatArray = self.buffer[REFERENCES.force_n.offset : REFERENCES.force_n.offset]
        given = locals()  # the keyword arguments, by field name
        for name in _FIELDS:
            if given[name] is not None:
                setattr(self, name, given[name])
        if force_n is not None:
            self.force_n = force_n

    q_rad = _Field()
    dq_rad_s = _Field()
    ddq_rad_s2 = _Field()
    p_m = _Field()
    dp_m_s = _Field()
    ddp_m_s2 = _Field()
    R = _Field()
    omega_rad_s = _Field()
    domega_rad_s2 = _Field()
    sliding_dir_world = _Field()
    contact_normal_world = _Field()

    @property
    def force_n(self) -> FloatArray:
        return self._force_n

    @force_n.setter
    def force_n(self, value: ArrayLike) -> None:
        array = np.asarray(value, dtype=float)
        if array.ndim != 1 or array.shape[0] > MAX_CONTACT_DIRECTIONS:
            raise ConfigError(
                f"References.force_n has shape {array.shape}; it must be (n_c,) with n_c <= {MAX_CONTACT_DIRECTIONS}"
            )
        start, n_c = REFERENCES.force_n.offset, array.shape[0]
        self.buffer[REFERENCES.force_n.offset : REFERENCES.force_n.stop] = 0.0
        self.buffer[start : start + n_c] = array
        self.buffer[REFERENCES.force_count.offset] = n_c
        self._force_n = self.buffer[start : start + n_c]

    def __copy__(self) -> References:
        """A copy owns its buffer: assigning a field of the copy leaves the original as it was."""
        other = References()
        other.buffer[:] = self.buffer
        other._force_n = other.buffer[REFERENCES.force_n.offset : REFERENCES.force_n.offset + self._force_n.shape[0]]
        return other

    def __deepcopy__(self, memo: dict[int, Any]) -> References:
        return copy.copy(self)

    def __repr__(self) -> str:
        fields = ", ".join(f"{name}={getattr(self, name).tolist()}" for name in (*_FIELDS, "force_n"))
        return f"References({fields})"
