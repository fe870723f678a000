"""The simulated technician: marks where the sweep starts and ends, as a person would with the probe in teach mode.

The technician palpates the spinous processes of the start and end vertebrae (default L5 and T1) and places the
probe on the skin over each; each mark lands off the true process by a seeded error (``TechnicianConfig.error_mm``,
normal, independent along the two skin directions). Every headless scan, the demo and the evaluation mark their
region this way.
"""

from __future__ import annotations

import numpy as np

from controller.sensing.region import ScanRegion
from controller.world.config import TechnicianConfig, WorldError
from controller.world.sim_world import SimWorld


class SimTechnician:
    def __init__(self, world: SimWorld, config: TechnicianConfig | None = None) -> None:
        self.world = world
        self.config = config or world.config.technician

    def mark_region(self) -> ScanRegion:
        c = self.config
        rng = np.random.default_rng(np.random.SeedSequence([c.seed, 0x7EC4]))
        start = self._mark(c.start_level, rng)
        end = self._mark(c.end_level, rng)
        return ScanRegion(
            start_world_m=start, end_world_m=end, start_level=c.start_level, end_level=c.end_level,
            marked_by=f"simulated technician (σ = {c.error_mm:g} mm, seed {c.seed})",
        )  # fmt: skip

    def _mark(self, level: str, rng: np.random.Generator) -> tuple[float, float, float]:
        names = [lv.name for lv in self.world.truth.levels]
        if level not in names:
            raise WorldError(f"the phantom has no level {level!r}; its levels are {names[0]}–{names[-1]}")
        tip = self.world.truth.level(level).sp_tip_mm
        dx, dy = self.config.error_mm * rng.standard_normal(2)
        p = self.world.patient_point_world_m(float(tip[0] + dx), float(tip[1] + dy))
        return float(p[0]), float(p[1]), float(p[2])
