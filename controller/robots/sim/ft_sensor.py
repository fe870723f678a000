"""Turn PyBullet's joint reaction at the F/T sensor joint into the contact wrench at the probe tip.

PyBullet reports the reaction of a fixed joint as the wrench the child link (the probe) exerts on the joint,
in the child's frame, with the moment taken about the child's centre of mass (checked in
tests/controller/robots/sim). In a static balance that reaction is minus the sum of everything else acting on
the probe: its weight (at the COM) and the contact wrench. The probe's inertia forces are neglected, as a real
sensor's gravity compensation does; at scanning accelerations they are below 1 mN.

The arithmetic is a compiled kernel: ``get_observation`` runs every control tick and numpy's per-call overhead
(two cross products and four rotations) cost ~20 µs of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba

from controller.types import FloatArray


@dataclass(frozen=True)
class ProbeInertial:
    """The probe below the sensor: mass and where its COM and tip lie in the probe link frame."""

    mass_kg: float
    com_in_probe_m: FloatArray  # (3,)
    tip_in_probe_m: FloatArray  # (3,)


def contact_wrench_world(
    reaction_child: FloatArray,
    R_world_probe: FloatArray,
    probe: ProbeInertial,
    gravity_world_m_s2: FloatArray,
    out: FloatArray,
) -> FloatArray:
    """(6,) [N, N·m] the environment's wrench on the probe at the tip, world axes, gravity-compensated."""
    _compensate(
        reaction_child,
        R_world_probe,
        probe.mass_kg,
        probe.com_in_probe_m,
        probe.tip_in_probe_m,
        gravity_world_m_s2,
        out,
    )
    return out


@numba.njit(cache=True)
def _compensate(
    reaction: FloatArray, R: FloatArray, mass: float, com: FloatArray, tip: FloatArray, g: FloatArray, out: FloatArray
) -> None:
    # f = −reaction_force − m Rᵀ g (probe frame); m_tip = −reaction_moment + (com − tip) × f; then rotate to world.
    f = [0.0, 0.0, 0.0]
    for i in range(3):
        f[i] = -reaction[i] - mass * (R[0, i] * g[0] + R[1, i] * g[1] + R[2, i] * g[2])
    r0, r1, r2 = com[0] - tip[0], com[1] - tip[1], com[2] - tip[2]
    m = [
        -reaction[3] + r1 * f[2] - r2 * f[1],
        -reaction[4] + r2 * f[0] - r0 * f[2],
        -reaction[5] + r0 * f[1] - r1 * f[0],
    ]
    for i in range(3):
        out[i] = R[i, 0] * f[0] + R[i, 1] * f[1] + R[i, 2] * f[2]
        out[3 + i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]


@numba.njit(cache=True)
def pose_from_position_quaternion(position: FloatArray, quaternion_xyzw: FloatArray, out: FloatArray) -> None:
    """out (4, 4) = [R(q) p; 0 1] for a quaternion (x, y, z, w), normalised here: PyBullet's are unit only to
    ~1e-7, which would leave R that far from orthonormal."""
    x, y, z, w = quaternion_xyzw[0], quaternion_xyzw[1], quaternion_xyzw[2], quaternion_xyzw[3]
    s = 2.0 / (x * x + y * y + z * z + w * w)
    out[0, 0] = 1 - s * (y * y + z * z)
    out[0, 1] = s * (x * y - z * w)
    out[0, 2] = s * (x * z + y * w)
    out[1, 0] = s * (x * y + z * w)
    out[1, 1] = 1 - s * (x * x + z * z)
    out[1, 2] = s * (y * z - x * w)
    out[2, 0] = s * (x * z - y * w)
    out[2, 1] = s * (y * z + x * w)
    out[2, 2] = 1 - s * (x * x + y * y)
    for i in range(3):
        out[i, 3] = position[i]
        out[3, i] = 0.0
    out[3, 3] = 1.0
