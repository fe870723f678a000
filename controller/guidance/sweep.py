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

    def _speed(self, t_s: float) -> float:
        v, T, ramp = self.speed_mm_s, self.duration_s, self.ramp_s
        if t_s <= 0 or t_s >= T:
            return 0.0
        if t_s < ramp:
            return v * 0.5 * (1 - math.cos(math.pi * t_s / ramp))
        if t_s > T - ramp:
            return v * 0.5 * (1 - math.cos(math.pi * (T - t_s) / ramp))
        return v

    def at(self, t_s: float) -> tuple[float, float]:
        """(y [mm], dy/dt [mm/s]) at sweep time t."""
        return self.start_y_mm + self._distance(t_s), self._speed(t_s)

    def progress(self, t_s: float) -> float:
        return self._distance(t_s) / self.length_mm

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """(y [mm], dy/dt [mm/s], progress 0..1) at sweep time t: ``at`` and ``progress`` in one evaluation."""
        distance = self._distance(t_s)
        return self.start_y_mm + distance, self._speed(t_s), distance / self.length_mm
