"""Teach mode behind one Protocol: a person (or the simulated expert) guides the arm while it is recorded.

On hardware the person's hands are the guiding input and ``set_guide_target`` has nothing to drive (the xArm's
manual mode, ``XArmRobot.start_teach``, is gravity-compensated by the arm itself). In simulation the guiding
input is a target pose and pressing force: the "hand" is a spring–damper pulling the probe toward the target
while the arm's own weight is compensated, so the arm is "light to drive" as the paper's kinesthetic teaching
needs. ``teach_step`` returns the next observation: on hardware after waiting for it, in simulation after
advancing the physics one tick.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from controller.robots.base import Observation
from controller.types import FloatArray


@runtime_checkable
class TeachableRobot(Protocol):
    def enter_teach_mode(self) -> None:
        """Gravity-compensate the arm and let the guiding input move it."""
        ...

    def set_guide_target(self, T_world_probe: FloatArray, press_force_n: float = 0.0) -> None:
        """Where the guiding hand holds the probe, (4, 4), and how hard it presses along the probe axis [N]."""
        ...

    def teach_step(self) -> Observation:
        """Advance to (simulation) or wait for (hardware) the next state; return it."""
        ...

    def exit_teach_mode(self) -> None:
        """Hold the arm where the demonstration left it; commands are accepted again."""
        ...
