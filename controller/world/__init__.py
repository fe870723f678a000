"""The simulated world: what a clinic's patient, scanner, depth camera and technician are, in simulation.

This package (with ``controller.robots.sim``, the PyBullet plant) is the only code besides evaluation that may read
a phantom (``models.phantom``) or render ultrasound (``models.ultrasound``). It hands the scan job the same parts a
real set-up does (``controller.scan.parts.ScanParts``): a ``Robot``, an ``UltrasoundSource``, a ``SurfaceSource``
from a depth camera, a ``ScanRegion`` marked by a (simulated) technician, and calibrations. The system side never
imports this package; ``import-linter`` contracts in ``make test`` hold it (see pyproject.toml).
"""

from controller.world.config import DepthCameraConfig, TechnicianConfig, WorldConfig, WorldError

# ``SimWorld`` (controller.world.sim_world) is imported where it is used: it loads PyBullet and pinocchio.
__all__ = ["DepthCameraConfig", "TechnicianConfig", "WorldConfig", "WorldError"]
