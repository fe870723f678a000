"""The desired values ζ^d (and their derivatives) the outer loop tracks at one instant."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.types import FloatArray


@dataclass
class References:
    """References at one control tick, world frame. Unset parts keep their defaults (hold still, no force)."""

    q_rad: FloatArray = field(default_factory=lambda: np.zeros(6))
    dq_rad_s: FloatArray = field(default_factory=lambda: np.zeros(6))
    ddq_rad_s2: FloatArray = field(default_factory=lambda: np.zeros(6))
    p_m: FloatArray = field(default_factory=lambda: np.zeros(3))  # tip position
    dp_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    ddp_m_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    R: FloatArray = field(default_factory=lambda: np.eye(3))  # tip orientation R_world_tip
    omega_rad_s: FloatArray = field(default_factory=lambda: np.zeros(3))  # world angular velocity
    domega_rad_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    force_n: FloatArray = field(default_factory=lambda: np.zeros(0))  # (n_c,) desired f_c in the contact basis
    sliding_dir_world: FloatArray = field(default_factory=lambda: np.zeros(3))  # unit, or zero when not sliding
    # Outward surface normal at the contact (unit), or zero: then the probe axis is taken as the normal.
    contact_normal_world: FloatArray = field(default_factory=lambda: np.zeros(3))
