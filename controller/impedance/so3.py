"""Exponential coordinates ωθ of rotations, eq. (18): exp and log maps on SO(3).

``log_map`` returns the principal value (θ ∈ [0, π]). It goes through scipy's quaternion conversion and
``atan2`` rather than the ``arccos`` of (18), because ``arccos`` loses half the digits of θ near 0 and near π
(its slope is infinite at ±1) and ``1 / (2 sin θ)`` divides by ~0 at both ends.

``log_sequence`` keeps a time series on one branch: a rotation about ω̂ by θ is also a rotation by θ + 2πn,
and at θ = π the principal value flips from +πω̂ to −πω̂. Statistics over demonstrations (the GMM of (14)) are
only meaningful on a continuous curve, so each sample takes the representative nearest the previous one.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

FloatArray = npt.NDArray[np.float64]

_TWO_PI = 2.0 * np.pi
_TINY_ANGLE_RAD = 1e-12  # below this the rotation axis carries no information


def skew(v: FloatArray) -> FloatArray:
    """(3,) -> (3, 3) cross-product matrix S(v), S(v) @ u = v × u."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(S: FloatArray) -> FloatArray:
    """Inverse of ``skew`` for the skew part of any (3, 3) matrix: (S − Sᵀ)/2 -> (3,)."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def exp_map(rotvec: FloatArray) -> FloatArray:
    """Rotation vectors ωθ (..., 3) [rad] -> rotation matrices (..., 3, 3) by Rodrigues' formula."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    flat = rotvec.reshape(-1, 3)
    return Rotation.from_rotvec(flat).as_matrix().reshape(*rotvec.shape[:-1], 3, 3)


def log_map(R: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) -> principal exponential coordinates ωθ (..., 3) [rad], θ ∈ [0, π]."""
    R = np.asarray(R, dtype=np.float64)
    flat = R.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(*R.shape[:-2], 3)


def nearest_branch(rotvec: FloatArray, previous: FloatArray) -> FloatArray:
    """The representative (θ + 2πn) ω̂ of the rotation ``rotvec`` (3,) closest to ``previous`` (3,)."""
    theta = float(np.linalg.norm(rotvec))
    if theta < _TINY_ANGLE_RAD:
        # Identity: its axis is undefined, so take the previous sample's axis and the nearest multiple of 2π.
        prev_norm = float(np.linalg.norm(previous))
        if prev_norm < np.pi:
            return np.asarray(rotvec, dtype=np.float64).copy()
        n = round(prev_norm / _TWO_PI)
        return (n * _TWO_PI / prev_norm) * np.asarray(previous, dtype=np.float64)
    axis = rotvec / theta
    along = float(axis @ previous)
    n = round((along - theta) / _TWO_PI)
    return (theta + n * _TWO_PI) * axis


def log_sequence(R_seq: FloatArray, start_near: FloatArray | None = None) -> FloatArray:
    """Rotations (N, 3, 3) -> exponential coordinates (N, 3) [rad] on one continuous branch.

    The first sample is the principal value (or the representative nearest ``start_near``, (3,)); each next
    sample is the representative nearest its predecessor, so the curve has no 2π or ±π jumps.
    """
    principal = log_map(np.asarray(R_seq, dtype=np.float64))
    out = np.empty_like(principal)
    previous = np.zeros(3) if start_near is None else np.asarray(start_near, dtype=np.float64)
    for i, rotvec in enumerate(principal):
        out[i] = rotvec if (i == 0 and start_near is None) else nearest_branch(rotvec, previous)
        previous = out[i]
    return out


def mean_rotation(R_samples: FloatArray) -> FloatArray:
    """Chordal L2 mean of rotations (N, 3, 3) -> (3, 3): the reference orientation the demos are logged about."""
    return Rotation.from_matrix(np.asarray(R_samples, dtype=np.float64).reshape(-1, 3, 3)).mean().as_matrix()


def log_about(R_seq: FloatArray, R_ref: FloatArray) -> FloatArray:
    """World-frame exponential coordinates of R relative to ``R_ref``: R = exp(S(ξ)) R_ref, ξ (N, 3) [rad].

    Left (world-axes) perturbations, so the covariance of ξ and the stiffness K_R^P built from it are in world
    axes, the frame the controller's tasks take their gains in.
    """
    R_seq = np.asarray(R_seq, dtype=np.float64)
    return log_sequence(R_seq @ np.asarray(R_ref, dtype=np.float64).T)
