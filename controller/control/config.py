"""Gains and weights of the two-loop controller (typed, validated; defaults tuned on the board experiment)."""

from __future__ import annotations

from dataclasses import dataclass

from controller.errors import ConfigError, UnknownChoice
from controller.qp.solvers import SOLVERS
from controller.safety.config import HARD_FORCE_CEILING_N  # no setting may command more contact force than this


@dataclass(frozen=True)
class ControllerConfig:
    # Outer loop (7). Motion gains are accelerations per error: [1/s²] and [1/s].
    posture_kp_per_s2: float = 0.0
    posture_kd_per_s: float = 2.0
    posture_weight: float = 1e-3
    position_kp_per_s2: float = 400.0
    position_kd_per_s: float = 40.0
    position_weight: float = 1.0
    orientation_kp_per_s2: float = 400.0
    orientation_kd_per_s: float = 40.0
    orientation_weight: float = 1.0
    force_kp: float = 1.0  # [N/N]
    force_ki_per_s: float = 50.0  # [1/s]
    force_weight: float = 1.0
    # The motion tasks are planned under the contact force the F/T sensor measures, not the one commanded, so a
    # force transient (a patient who moves) yields the probe along the normal, not sideways (controller.qp.builder).
    motion_under_measured_force: bool = True
    # Inner loop (13).
    force_max_n: float = 25.0  # upper bound on the commanded normal force in (11b)
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if not 0 < self.force_max_n <= HARD_FORCE_CEILING_N:
            raise ConfigError(
                f"force_max_n={self.force_max_n} N is not allowed; it must be in (0, {HARD_FORCE_CEILING_N}] N "
                "(the hard ceiling no setting can raise)"
            )
        if self.solver not in SOLVERS:
            raise UnknownChoice("solver", self.solver, allowed=tuple(SOLVERS))
        for name in ("posture_weight", "position_weight", "orientation_weight", "force_weight"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name}={getattr(self, name)} is not allowed; weights must be positive")
