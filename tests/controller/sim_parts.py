"""The simulated set-up's parts for tests that run the scan job (the scan, the faults, the worker)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def sim_parts(phantom_dir: Path, *, start_level: str = "L3", rendering: str = "inline", **world: Any) -> Any:
    """The simulated set-up's parts with the phantom on the table; short test sweeps start at L3 (a lumbar stretch
    where every frame shows a spinous process)."""
    from controller.world import TechnicianConfig, WorldConfig
    from controller.world.parts import sim_scan_parts
    from controller.world.sim_world import SimWorld

    config = WorldConfig(
        phantom_dir=phantom_dir, rendering=rendering, technician=TechnicianConfig(start_level=start_level), **world
    )  # type: ignore[arg-type]
    return sim_scan_parts(SimWorld(config))
