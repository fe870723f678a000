"""Desired contact-force profiles f^d(t) of Section IV-A, validated against the configured ceiling."""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ConfigError, UnknownChoice


class ForceReference(abc.ABC):
    name: str = ""

    @abc.abstractmethod
    def at(self, t_s: float) -> float:
        """Desired pressing force [N] at experiment time t."""

    def validate(self, duration_s: float, ceiling_n: float) -> None:
        """Refuse a profile that would ask for a negative force or more than the ceiling within the run."""
        samples = np.array([self.at(t) for t in np.linspace(0.0, duration_s, 601)])
        if samples.min() < 0:
            raise ConfigError(f"reference {self.name!r} asks for {samples.min():.3g} N; contact forces must be >= 0 N")
        if samples.max() > ceiling_n:
            raise ConfigError(
                f"reference {self.name!r} asks for {samples.max():.3g} N, above the configured ceiling of "
                f"{ceiling_n:g} N"
            )


@dataclass(frozen=True)
class SineForce(ForceReference):
    """f_1^d = 5 sin(πt/3) + 10 N of the paper."""

    offset_n: float = 10.0
    amplitude_n: float = 5.0
    period_s: float = 6.0
    name: str = "sine"

    def at(self, t_s: float) -> float:
        return self.offset_n + self.amplitude_n * math.sin(2 * math.pi * t_s / self.period_s)


@dataclass(frozen=True)
class StepForce(ForceReference):
    """f_2^d = 15 N of the paper."""

    force_n: float = 15.0
    name: str = "step"

    def at(self, t_s: float) -> float:
        return self.force_n


REFERENCES = {"sine": SineForce, "step": StepForce}


def make_force_reference(name: str, force_n: float | None = None) -> ForceReference:
    """``sine`` or ``step``; ``force_n`` overrides the step level or the sine's offset."""
    if name not in REFERENCES:
        raise UnknownChoice("reference", name, allowed=tuple(REFERENCES))
    if force_n is None:
        return REFERENCES[name]()
    return StepForce(force_n=force_n) if name == "step" else SineForce(offset_n=force_n)
