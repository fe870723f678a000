"""Does a gain schedule keep the probe under the speed cap near the patient? The check approval runs.

The scan's references move at most ``reference_speed_mm_s`` (sweep + lateral corrections share one budget:
``controller.guidance.lateral``, ``controller.scan.plan``). How fast the probe itself moves depends on the
impedance: the lateral reference is followed without velocity feed-forward, through m ë + D ė + K e = 0 on the
error, so along each of the loop's modes (the damping rule puts D on K's axes) the probe's speed is the reference's
speed filtered by h(s) = ω² / (s² + 2ζω s + ω²). For any reference speed bounded by v,

    max_t |ṗ(t)| ≤ v · ∫₀^∞ |h(τ)| dτ = v · (1 + x) / (1 − x),   x = exp(−π ζ / √(1 − ζ²))   (1 for ζ ≥ 1),

which depends on the damping ratio alone: 1 for a critically damped or overdamped loop, 1.10 at ζ = 0.7, 1.39 at
0.5, 2.6 at 0.25. (A high stiffness alone does not overshoot; it makes the loop faster, not less damped.) The check
takes the least damping ratio of the schedule, at its samples and midpoints (``closed_loop_damping_ratio``, which
needs no shared axes), multiplies its gain by the planned reference speed and refuses the schedule if the product
exceeds the cap less its margin. It needs no simulation and runs in milliseconds, so approval always runs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.gains import closed_loop_damping_ratio
from controller.impedance.schedule import GainSchedule

SPEED_CAP_MM_S = 10.0  # the safety layer's cap near the patient (controller.safety.config.MotionLimits)
APPROVAL_MARGIN = 0.05  # the probe's worst speed must stay this fraction under the cap
PLANNED_REFERENCE_SPEED_MM_S = 8.0  # sweep + lateral budget (controller.scan.plan.REFERENCE_SPEED_LIMIT_MM_S)


@dataclass(frozen=True)
class SpeedCheck:
    """The outcome: the worst speed gain of the schedule's loop and the probe speed it allows on the planned sweep."""

    damping_ratio: float  # the least of the translational loop over the schedule
    speed_gain: float  # ∫|h| dt at that damping ratio (≥ 1)
    worst_progress: float  # where along the schedule (0..1) that worst sample lies
    reference_speed_mm_s: float
    peak_speed_mm_s: float  # speed_gain × reference_speed_mm_s
    cap_mm_s: float
    margin: float

    @property
    def allowed_mm_s(self) -> float:
        return self.cap_mm_s * (1.0 - self.margin)

    @property
    def ok(self) -> bool:
        return self.peak_speed_mm_s <= self.allowed_mm_s

    @property
    def detail(self) -> str:
        return (
            f"damping ratio {self.damping_ratio:.3f} at {100 * self.worst_progress:.0f} % of the sweep amplifies the "
            f"{self.reference_speed_mm_s:g} mm/s reference {self.speed_gain:.3f}×"
        )


def speed_gain(damping_ratio: float) -> float:
    """∫₀^∞ |h(t)| dt of h(s) = ω² / (s² + 2ζω s + ω²): the worst ratio of a mode's speed to its reference's, over
    every reference whose speed is bounded (h ≥ 0 for ζ ≥ 1, so 1; below, the alternating lobes add up)."""
    if not damping_ratio > 0:
        raise ImpedanceConfigError(f"damping_ratio={damping_ratio}; a loop without damping has no bounded speed")
    if damping_ratio >= 1.0:
        return 1.0
    x = math.exp(-math.pi * damping_ratio / math.sqrt(1.0 - damping_ratio**2))
    return (1.0 + x) / (1.0 - x)


def check_schedule(
    schedule: GainSchedule,
    reference_speed_mm_s: float = PLANNED_REFERENCE_SPEED_MM_S,
    cap_mm_s: float = SPEED_CAP_MM_S,
    margin: float = APPROVAL_MARGIN,
) -> SpeedCheck:
    """The translational loop's worst speed gain over the schedule's samples and midpoints, against the cap."""
    if not (np.isfinite(reference_speed_mm_s) and reference_speed_mm_s > 0):
        raise ImpedanceConfigError(f"reference_speed_mm_s={reference_speed_mm_s}; it must be > 0")
    if not (np.isfinite(cap_mm_s) and cap_mm_s > 0 and 0 <= margin < 1):
        raise ImpedanceConfigError(f"cap_mm_s={cap_mm_s}, margin={margin}; allowed: cap > 0, 0 <= margin < 1")
    table = schedule.table
    mid = 0.5 * (table[1:] + table[:-1])
    zeta = closed_loop_damping_ratio(
        np.concatenate([table[:, 0], mid[:, 0]]),
        np.concatenate([table[:, 1], mid[:, 1]]),
        schedule.ranges.apparent_mass_kg,
    )
    axis = np.asarray(schedule.progress if schedule.progress is not None else schedule.time_s - schedule.time_s[0])
    axis = axis / max(float(axis[-1]), 1e-12)
    where = np.concatenate([axis, 0.5 * (axis[1:] + axis[:-1])])
    worst = int(np.argmin(zeta))
    gain = speed_gain(float(zeta[worst]))
    return SpeedCheck(
        damping_ratio=float(zeta[worst]),
        speed_gain=gain,
        worst_progress=float(where[worst]),
        reference_speed_mm_s=reference_speed_mm_s,
        peak_speed_mm_s=gain * reference_speed_mm_s,
        cap_mm_s=cap_mm_s,
        margin=margin,
    )
