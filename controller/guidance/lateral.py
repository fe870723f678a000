"""Lateral guidance (Fig. 4): the detector's spinous-process offset becomes the probe's lateral reference.

Each detection places the spinous process at a point of the patient frame (its image offset along the probe's
x axis). A track of the process's lateral position x_sp as a function of the cranial coordinate y is kept by an
alpha–beta filter over y (position and slope dx/dy), so that the reference anticipates the curve instead of
lagging it. A detection is used only if the network is confident and it falls within a gate around the
prediction; otherwise it counts as a miss and the track coasts on its slope. Misses never move the probe
sideways by more than the prediction, and the reference's lateral rate is limited, so a false detection cannot
jerk the probe.

The lateral rate also shares one speed budget with the sweep: sweep speed + lateral rate (a bound on the
reference's speed in any direction) stays within ``speed_budget_mm_s`` (80 % of the safety layer's 10 mm/s cap near
the patient), whatever the sweep speed, so that the sweep and the corrections together leave the impedance a
margin under the cap. The sweep's speed ẏ
is read from the reference's own cranial steps (``reference_mm`` is called once a tick with the sweep's y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.errors import ConfigError


@dataclass(frozen=True)
class LateralConfig:
    min_confidence: float = 0.5  # below this a detection is treated as a miss
    gate_mm: float = 8.0  # accept measurements within this of the prediction
    alpha: float = 0.35  # position gain of the alpha–beta filter (per accepted frame)
    beta: float = 0.05  # slope gain
    max_slope: float = 1.0  # |dx/dy| the spine's midline can plausibly have (45°)
    max_rate_mm_s: float = 4.0  # lateral speed of the reference
    speed_budget_mm_s: float = 8.0  # total speed of the reference, sweep and lateral (see the module docstring)
    reacquire_after_misses: int = 15  # widen the gate after this many consecutive misses (1.5 s at 10 Hz)
    slope_step_mm: float = 0.1  # below this cranial travel per frame the slope is not observable (see update)

    def __post_init__(self) -> None:
        if not 0 < self.alpha <= 1 or not 0 <= self.beta <= 1:
            raise ConfigError(
                f"lateral filter gains alpha={self.alpha}, beta={self.beta}; allowed 0<alpha<=1, 0<=beta<=1"
            )
        if self.gate_mm <= 0 or self.max_rate_mm_s <= 0 or self.slope_step_mm <= 0:
            raise ConfigError("lateral gate_mm, max_rate_mm_s and slope_step_mm must be positive")
        if not math.isfinite(self.speed_budget_mm_s) or self.speed_budget_mm_s <= 0:
            raise ConfigError(f"lateral speed_budget_mm_s={self.speed_budget_mm_s}; it must be a finite number > 0")

    def lateral_rate_mm_s(self, sweep_speed_mm_s: float) -> float:
        """The lateral rate the reference may have while the sweep moves at ``sweep_speed_mm_s``: max_rate_mm_s, or
        less, so that sweep + lateral stays within the budget (0 when the sweep alone uses all of it)."""
        return max(0.0, min(self.max_rate_mm_s, self.speed_budget_mm_s - sweep_speed_mm_s))


@dataclass(frozen=True)
class LateralEstimate:
    """The track after one frame: where the spinous process is estimated at ``y_mm``."""

    y_mm: float
    x_mm: float  # estimated lateral position of the spinous process (patient frame)
    slope: float  # dx/dy
    accepted: bool
    innovation_mm: float  # measurement − prediction (NaN for a miss)
    consecutive_misses: int


class LateralGuidance:
    """The spinous-process track in the patient frame and the rate-limited lateral reference derived from it."""

    def __init__(self, x0_mm: float, y0_mm: float, config: LateralConfig | None = None) -> None:
        self.config = config or LateralConfig()
        self.x_mm, self.slope, self.y_mm = float(x0_mm), 0.0, float(y0_mm)
        self.misses = 0
        self.accepted = 0
        self._reference_mm = float(x0_mm)
        self._reference_y_mm: float | None = None  # the cranial y of the last reference

    def predict(self, y_mm: float) -> float:
        return self.x_mm + self.slope * (y_mm - self.y_mm)

    def update(self, y_mm: float, measurement_x_mm: float | None, confidence: float) -> LateralEstimate:
        """One frame: ``measurement_x_mm`` is the detected process's lateral position (None when not detected)."""
        c = self.config
        predicted = self.predict(y_mm)
        # The gate widens to reacquire a track that was lost, never before one was held: at the start the prior is
        # the technician's mark (a few mm off), and a structure beside the spine (a deep image's false detection a
        # fixed 12–14 mm from the probe) taken through a wide gate would lead the probe away after it.
        lost = self.accepted > 0 and self.misses >= c.reacquire_after_misses
        gate = c.gate_mm * (2.0 if lost else 1.0)
        innovation = float("nan")
        ok = measurement_x_mm is not None and confidence >= c.min_confidence
        if ok:
            assert measurement_x_mm is not None
            innovation = measurement_x_mm - predicted
            ok = abs(innovation) <= gate
        dy = y_mm - self.y_mm
        if ok:
            self.x_mm = predicted + c.alpha * innovation
            # The slope's share of an innovation is slope error × dy: with the probe standing (pressing on,
            # tilting) an innovation is noise, and innovation / dy would throw the slope to its bound. The gain
            # dy / (dy² + step²) is 1/dy while travelling and falls to 0 as dy does.
            self.slope += c.beta * innovation * dy / (dy * dy + c.slope_step_mm**2)
            self.slope = max(-c.max_slope, min(c.max_slope, self.slope))
            self.misses = 0
            self.accepted += 1
        else:
            self.x_mm = predicted
            self.misses += 1
        self.y_mm = y_mm
        return LateralEstimate(y_mm, self.x_mm, self.slope, ok, innovation, self.misses)

    def reference_mm(self, y_mm: float, dt_s: float) -> float:
        """The probe's lateral reference at ``y_mm``: the track's prediction, moved at most rate·dt per call, the rate
        being ``lateral_rate_mm_s`` of the sweep's speed over this call (|Δy| / dt)."""
        target = self.predict(y_mm)
        last_y = self._reference_y_mm
        sweep_mm_s = abs(y_mm - last_y) / dt_s if last_y is not None and dt_s > 0 else 0.0
        self._reference_y_mm = y_mm
        step = self.config.lateral_rate_mm_s(sweep_mm_s) * dt_s
        self._reference_mm += max(-step, min(step, target - self._reference_mm))
        return self._reference_mm
