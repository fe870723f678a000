"""The scan plan: everything a scan needs, validated before the robot moves.

Errors name the field, the value and what is allowed (``ScanPlanError``). Force presets by BMI are the console's
(the backend's ``ForcePreset`` table); ``force_for_bmi`` holds the defaults used by the command line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from controller.errors import ConfigError
from controller.limits import BMI_RANGE, FORCE_RANGE_N  # the one definition, shared with the API and the CLI

SPEED_CAP_MM_S = 10.0  # the safety layer's default speed limit near the patient
# The references' own speed (sweep + lateral corrections) stays this fraction below the cap: the room the impedance
# has to lag and overshoot in (approval checks a gain model against it: controller.impedance.speed).
SPEED_MARGIN = 0.2
REFERENCE_SPEED_LIMIT_MM_S = SPEED_CAP_MM_S * (1.0 - SPEED_MARGIN)  # 8 mm/s: LateralConfig.speed_budget_mm_s
MIN_LATERAL_RATE_MM_S = 2.0  # the lateral guidance keeps at least this much of the budget at any planned speed
MAX_SWEEP_SPEED_MM_S = REFERENCE_SPEED_LIMIT_MM_S - MIN_LATERAL_RATE_MM_S  # 6 mm/s
DEFAULT_SWEEP_SPEED_MM_S = 3.0  # the paper's

# Default force presets [N] by BMI (the paper used 7–15 N on a phantom and 10 N on a volunteer of normal BMI):
# thicker soft tissue needs more pressure for the same coupling and image depth.
DEFAULT_FORCE_PRESETS: tuple[tuple[float, float, float], ...] = (
    (BMI_RANGE[0], 18.5, 7.0),
    (18.5, 25.0, 9.0),
    (25.0, 30.0, 11.0),
    (30.0, BMI_RANGE[1], 13.0),
)


class ScanPlanError(ConfigError):
    """A scan plan field is outside what is allowed; nothing has moved."""


def force_for_bmi(bmi: float) -> float:
    """The default preset's target force for a BMI."""
    if not (math.isfinite(bmi) and BMI_RANGE[0] <= bmi < BMI_RANGE[1]):
        raise ScanPlanError(f"bmi={bmi} is outside the physiological range {BMI_RANGE[0]}–{BMI_RANGE[1]} kg/m²")
    for low, high, force in DEFAULT_FORCE_PRESETS:
        if low <= bmi < high:
            return force
    raise AssertionError("the presets cover BMI_RANGE")  # pragma: no cover


@dataclass(frozen=True)
class ScanPlan:
    """How to scan (not where: the region comes from a person's marks, the back from the depth camera)."""

    target_force_n: float
    speed_mm_s: float = DEFAULT_SWEEP_SPEED_MM_S
    gains_file: Path | None = None  # an approved sonospine.gains/1 file; None: the documented default gains
    friction_mu: float = 0.05  # the controller's model of the probe on gel-covered skin
    imaging: Literal["process", "inline"] = "process"  # detection in a child process, or in the loop's process
    sweep_margin_mm: float = 15.0  # the sweep starts this far below the start mark and ends this far past the end
    sweep_limit_mm: float | None = None  # scan only this much of the region (short test and calibration runs)
    correct_normal: bool = True  # correct the fitted back's normal from the contact force (guidance.normal)

    def __post_init__(self) -> None:
        low, high = FORCE_RANGE_N
        if not (math.isfinite(self.target_force_n) and low <= self.target_force_n <= high):
            raise ScanPlanError(f"target_force_n={self.target_force_n} N is outside the allowed range {low}–{high} N")
        if not (math.isfinite(self.speed_mm_s) and 0 < self.speed_mm_s <= MAX_SWEEP_SPEED_MM_S):
            raise ScanPlanError(
                f"speed_mm_s={self.speed_mm_s} is not allowed; the sweep speed must be in (0, {MAX_SWEEP_SPEED_MM_S}] "
                f"mm/s: with at least {MIN_LATERAL_RATE_MM_S} mm/s of lateral correction it stays within "
                f"{REFERENCE_SPEED_LIMIT_MM_S:g} mm/s, {100 * SPEED_MARGIN:.0f} % under the safety layer's speed cap "
                f"near the patient ({SPEED_CAP_MM_S} mm/s)"
            )
        if not 0 <= self.friction_mu <= 1:
            raise ScanPlanError(f"friction_mu={self.friction_mu} is not allowed; use 0 <= μ <= 1")
        if self.imaging not in ("process", "inline"):
            raise ScanPlanError(f"imaging={self.imaging!r} is not known; allowed: process, inline")
        if self.gains_file is not None and not Path(self.gains_file).is_file():
            raise ScanPlanError(f"gains_file={self.gains_file} does not exist")
        if self.gains_file is not None:
            self._check_gains_speed(Path(self.gains_file))
        if not 0 <= self.sweep_margin_mm <= 40:
            raise ScanPlanError(f"sweep_margin_mm={self.sweep_margin_mm} is not allowed; use 0–40 mm")
        if self.sweep_limit_mm is not None and not 5 <= self.sweep_limit_mm <= 800:
            raise ScanPlanError(f"sweep_limit_mm={self.sweep_limit_mm} is not allowed; use 5–800 mm or none")

    def _check_gains_speed(self, gains_file: Path) -> None:
        """The gains' impedance must keep the probe under the cap at this plan's reference speed (sweep + lateral):
        the check approval runs (controller.impedance.speed), here for any gains file, however it was approved."""
        from controller.guidance.lateral import LateralConfig
        from controller.impedance.errors import ImpedanceError
        from controller.impedance.gains_file import load_schedule
        from controller.impedance.speed import check_schedule

        reference_mm_s = self.speed_mm_s + LateralConfig().lateral_rate_mm_s(self.speed_mm_s)
        try:
            check = check_schedule(load_schedule(gains_file), reference_speed_mm_s=reference_mm_s)
        except (ImpedanceError, OSError, ValueError) as error:
            raise ScanPlanError(f"gains_file={gains_file}: {error}") from error
        if not check.ok:
            raise ScanPlanError(
                f"gains_file={gains_file}: peak probe speed {check.peak_speed_mm_s:.2f} mm/s ({check.detail}); "
                f"allowed: 0–{check.allowed_mm_s:.2f} mm/s, under the cap near the patient ({check.cap_mm_s} mm/s)"
            )
