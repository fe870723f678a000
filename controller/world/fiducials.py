"""Fiducial spheres placed in the simulated scene, for the depth camera's extrinsic calibration (visual only: the
depth render sees them, the physics does not)."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from controller.types import FloatArray
from controller.world.sim_world import SimWorld

FIDUCIAL_RADIUS_M = 0.012
# Spread around the patient in all three directions, within the arm's reach with the probe pointing down, in the
# camera's view, and clear of the back (world frame [m]).
FIDUCIALS_WORLD_M = (
    (0.33, -0.12, 0.13),
    (0.53, -0.10, 0.17),
    (0.35, 0.04, 0.21),
    (0.51, 0.07, 0.13),
    (0.34, 0.19, 0.15),
    (0.52, 0.21, 0.22),
)


def place_fiducials(
    world: SimWorld, centers_world_m: FloatArray | None = None, radius_m: float = FIDUCIAL_RADIUS_M
) -> list[int]:
    """Add the spheres; returns their body ids."""
    centers = np.asarray(FIDUCIALS_WORLD_M if centers_world_m is None else centers_world_m, float)
    client = world.robot.client_id
    ids = []
    for center in centers:
        shape = pb.createVisualShape(
            pb.GEOM_SPHERE, radius=radius_m, rgbaColor=(0.95, 0.6, 0.1, 1.0), physicsClientId=client
        )
        ids.append(int(pb.createMultiBody(0.0, -1, shape, basePosition=center.tolist(), physicsClientId=client)))
    return ids


def remove_fiducials(world: SimWorld, ids: list[int]) -> None:
    for body in ids:
        pb.removeBody(body, physicsClientId=world.robot.client_id)
