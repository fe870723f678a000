"""The scan region: where on the back the sweep starts and ends, as a person marked it.

A technician guides the probe onto the lowest vertebra to scan (default L5) and the highest (default T1) in teach
mode, or clicks them on the depth image in the console; in simulation a simulated technician does the same with a
realistic error (``controller.world.technician``). The system knows the spine only through these two marks.

**Scan frame S** (the system's patient frame, built from the marks): origin at the start mark; y from the start
towards the end mark, level (perpendicular to the robot base's vertical: the patient lies on a level table); z up,
out of the back (posterior, the robot's +z); x = y × z, to the patient's right. Images, the volume, the coronal
image and the measured curves are all in S; ``y`` is the distance along the spine from the start mark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.errors import RegionError
from controller.types import FloatArray
from models.spine_levels import ALL_LEVELS

LEVELS = ALL_LEVELS  # from the head down; a region's start must lie below its end
SWEEP_LENGTH_RANGE_MM = (60.0, 750.0)  # a region shorter or longer than this is a marking mistake
UP_WORLD = np.array([0.0, 0.0, 1.0])  # the robot base is mounted level


@dataclass(frozen=True)
class ScanRegion:
    """Two marks on the back, robot (world) frame [m]: the start (caudal) and the end (cranial) of the sweep."""

    start_world_m: tuple[float, float, float]
    end_world_m: tuple[float, float, float]
    start_level: str = "L5"
    end_level: str = "T1"
    marked_by: str = "technician"

    def __post_init__(self) -> None:
        for name in ("start_level", "end_level"):
            if getattr(self, name) not in LEVELS:
                raise RegionError(
                    f"{name}={getattr(self, name)!r} is not a vertebral level; allowed: C1–C7, T1–T12, L1–L5, S1"
                )
        if LEVELS.index(self.start_level) <= LEVELS.index(self.end_level):
            raise RegionError(
                f"the region starts at {self.start_level} and ends at {self.end_level}: the start must be the lower "
                "(caudal) level, the sweep runs from the waist to the neck; mark the points again"
            )
        for name in ("start_world_m", "end_world_m"):
            p = np.asarray(getattr(self, name), dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)) or np.linalg.norm(p) > 2.0:
                raise RegionError(f"{name}={getattr(self, name)} must be a finite point within 2 m of the robot")
        length = self.length_mm
        lo, hi = SWEEP_LENGTH_RANGE_MM
        if not lo <= length <= hi:
            raise RegionError(
                f"the marks are {length:.0f} mm apart (along the table); a scan region must be {lo:.0f}–{hi:.0f} mm "
                "long: mark the start and the end again"
            )

    @property
    def levels(self) -> tuple[str, ...]:
        """The levels the region covers, cranial first (e.g. T1 … L5)."""
        return LEVELS[LEVELS.index(self.end_level) : LEVELS.index(self.start_level) + 1]

    @property
    def length_mm(self) -> float:
        """Distance between the marks along the table (the sweep's direction), mm."""
        d = np.subtract(self.end_world_m, self.start_world_m)
        return 1e3 * float(np.linalg.norm(d - (d @ UP_WORLD) * UP_WORLD))

    def T_world_scan(self) -> FloatArray:
        """(4, 4) the scan frame S in the world (see the module docstring)."""
        start, end = np.asarray(self.start_world_m, float), np.asarray(self.end_world_m, float)
        d = end - start
        y = d - (d @ UP_WORLD) * UP_WORLD
        y /= np.linalg.norm(y)
        z = UP_WORLD.copy()
        x = np.cross(y, z)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, start
        return T
