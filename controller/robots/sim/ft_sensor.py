"""Turn PyBullet's joint reaction at the F/T sensor joint into the contact wrench at the probe tip.

PyBullet reports the reaction of a fixed joint as the wrench the child link (the probe) exerts on the joint,
in the child's frame, with the moment taken about the child's centre of mass (checked in
tests/controller/robots/sim). In a static balance that reaction is minus the sum of everything else acting on
the probe: its weight (at the COM) and the contact wrench. The probe's inertia forces are neglected, as a real
sensor's gravity compensation does; at scanning accelerations they are below 1 mN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.robots.base import FloatArray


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
    weight_probe = probe.mass_kg * (R_world_probe.T @ gravity_world_m_s2)
    force_probe = -reaction_child[:3] - weight_probe
    moment_about_com = -reaction_child[3:]
    # Shift the moment from the COM to the tip: m_tip = m_com + (p_com - p_tip) x f.
    moment_about_tip = moment_about_com + np.cross(probe.com_in_probe_m - probe.tip_in_probe_m, force_probe)
    out[:3] = R_world_probe @ force_probe
    out[3:] = R_world_probe @ moment_about_tip
    return out
