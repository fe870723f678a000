"""Progress along the spine: constant speed (the paper's 3 mm/s) with smooth, bounded-jerk start and end."""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.errors import ConfigError


@dataclass(frozen=True)
class SweepProfile:
    """y(t) in the patient frame [mm], cranial: from ``start_y_mm`` to ``end_y_mm`` at ``speed_mm_s``."""

    start_y_mm: float
    end_y_mm: float
    speed_mm_s: float = 3.0
    ramp_s: float = 1.0  # speed rises as a raised cosine over this time (no step in acceleration)

    def __post_init__(self) -> None:
        if self.end_y_mm <= self.start_y_mm:
            raise ConfigError(f"sweep end_y_mm={self.end_y_mm} must be above start_y_mm={self.start_y_mm} (cranial)")
        if self.speed_mm_s <= 0:
            raise ConfigError(f"sweep speed_mm_s={self.speed_mm_s} must be > 0")

    @property
    def length_mm(self) -> float:
        return self.end_y_mm - self.start_y_mm

    @property
    def duration_s(self) -> float:
        # The raised-cosine ramps each lose ramp_s/2 of travel at full speed.
        return self.length_mm / self.speed_mm_s + self.ramp_s

    def _distance(self, t_s: float) -> float:
        v, T, ramp = self.speed_mm_s, self.duration_s, self.ramp_s
        if t_s <= 0:
            return 0.0
        if t_s >= T:
            return self.length_mm
        if t_s < ramp:
            return v * (t_s / 2 - ramp / (2 * math.pi) * math.sin(math.pi * t_s / ramp))
        if t_s > T - ramp:
            return self.length_mm - self._distance(T - t_s)
        return v * (t_s - ramp / 2)

    def at(self, t_s: float) -> tuple[float, float]:
        """(y [mm], dy/dt [mm/s]) at sweep time t."""
        v, T, ramp = self.speed_mm_s, self.duration_s, self.ramp_s
        if t_s <= 0 or t_s >= T:
            speed = 0.0
        elif t_s < ramp:
            speed = v * 0.5 * (1 - math.cos(math.pi * t_s / ramp))
        elif t_s > T - ramp:
            speed = v * 0.5 * (1 - math.cos(math.pi * (T - t_s) / ramp))
        else:
            speed = v
        return self.start_y_mm + self._distance(t_s), speed

    def progress(self, t_s: float) -> float:
        return self._distance(t_s) / self.length_mm
