"""The clinical input ranges, defined once: the API's schemas, the presets, the command line and the worker's
scan plan all read them here, so a value one layer accepts is never refused by another after the robot moved.

Plain numbers and no imports beyond the standard library: the backend and the command line import this module at
start-up, and it must not pull in the control stack.

Why these numbers:

- **Scan force 2–20 N.** Below 2 N the probe loses acoustic coupling; above 20 N the pressure becomes
  uncomfortable, and the safety layer warns at 18 N and stops at 25 N (``controller.safety.config.ForceLimits``),
  so a target above 20 N would leave the force controller no room before the stop. A BMI preset's force is a scan
  force: presets use the same range.
- **BMI 10–70 kg/m².** Outside it the numbers are a typing error, not a patient (height and weight are checked
  separately).
- **Demonstrations** (what a person or the simulated expert recorded while guiding the arm): the force stays
  below the safety stop, the probe stays within the arm's reach, moves at hand-guiding speeds, and one
  demonstration is one sweep of a back (at most 5 minutes at the 20 Hz sampling).
- **Calibrations**: a probe mount is centimetres from the flange, an F/T sensor's bias a few newtons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` of a physical quantity, with its unit for messages."""

    low: float
    high: float
    unit: str

    def __contains__(self, value: object) -> bool:
        return isinstance(value, int | float) and math.isfinite(value) and self.low <= value <= self.high

    def describe(self) -> str:
        """``"2–20 N"``: how error messages name the range."""
        return f"{self.low:g}–{self.high:g} {self.unit}"

    def as_tuple(self) -> tuple[float, float]:
        return (self.low, self.high)


SCAN_FORCE_N = Range(2.0, 20.0, "N")
"""Target contact force of a scan, explicit or from a preset."""

PRESET_FORCE_N = SCAN_FORCE_N
"""A BMI preset's force is the force its scans use."""

BMI_KG_M2 = Range(10.0, 70.0, "kg/m²")
"""A patient's BMI, and the BMI ranges presets may cover."""

# Tuple forms for code that unpacks them (``controller.scan.plan``).
FORCE_RANGE_N = SCAN_FORCE_N.as_tuple()
BMI_RANGE = BMI_KG_M2.as_tuple()

# --- demonstrations (sonospine.demo/1) ---

DEMO_MAX_FORCE_N = 25.0
"""|f| of the recorded wrench: at most the safety layer's stop force (a demonstration above it is not a scan)."""
DEMO_MAX_TORQUE_NM = 5.0
"""|τ| of the recorded wrench at the probe tip."""
DEMO_MAX_REACH_M = 1.0
"""|p| of the probe tip from the robot base: the xArm 6 reaches 0.7 m, plus the probe."""
DEMO_MAX_SPEED_M_S = 0.5
"""|v| of the probe tip while a person guides it (ISO 10218's reduced speed for hand guiding is 0.25 m/s)."""
DEMO_MAX_ANGULAR_SPEED_RAD_S = 3.0
"""|ω| of the probe."""
DEMO_MAX_DURATION_S = 300.0
DEMO_MAX_SAMPLES = 6001
"""300 s at 20 Hz, and the first sample."""

# --- robot calibration ---

CALIBRATION_MAX_OFFSET_M = 0.5
"""|t| of ``T_flange_probe``: the probe tip is within half a metre of the flange."""
CALIBRATION_MAX_BIAS_FORCE_N = 50.0
CALIBRATION_MAX_BIAS_TORQUE_NM = 5.0
CALIBRATION_ROTATION_TOLERANCE = 1e-6
"""|RᵀR − I| of ``T_flange_probe``'s rotation."""
