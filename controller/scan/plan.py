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
    phantom_dir: Path  # a phantom built by `sonospine phantom make` (skin.obj, truth.json, ...)
    target_force_n: float
    speed_mm_s: float = 3.0
    gains_file: Path | None = None  # an approved sonospine.gains/1 file; None: the documented default gains
    start_y_mm: float | None = None  # sweep start in the patient frame; default: 15 mm caudal of the lowest level
    end_y_mm: float | None = None  # default: 15 mm cranial of the highest level
    friction_mu: float = 0.05  # probe on gel-covered skin
    frame_rate_hz: float = 10.0
    imaging: Literal["process", "inline"] = "process"
    render_scale: float = 0.25  # ultrasound formed at 0.5 mm and upsampled to 640 × 480 (see bench ultrasound)
    patient_origin_world_m: tuple[float, float, float] = (0.42, -0.19, 0.06)  # L5 tip over the table

    def __post_init__(self) -> None:
        low, high = FORCE_RANGE_N
        if not (math.isfinite(self.target_force_n) and low <= self.target_force_n <= high):
            raise ScanPlanError(f"target_force_n={self.target_force_n} N is outside the allowed range {low}–{high} N")
        if not (math.isfinite(self.speed_mm_s) and 0 < self.speed_mm_s <= SPEED_CAP_MM_S):
            raise ScanPlanError(
                f"speed_mm_s={self.speed_mm_s} is not allowed; the sweep speed must be in (0, {SPEED_CAP_MM_S}] mm/s "
                "(the safety layer's speed cap near the patient)"
            )
        if not 0 <= self.friction_mu <= 1:
            raise ScanPlanError(f"friction_mu={self.friction_mu} is not allowed; use 0 <= μ <= 1")
        if not 1 <= self.frame_rate_hz <= 30:
            raise ScanPlanError(f"frame_rate_hz={self.frame_rate_hz} is not allowed; use 1–30 Hz")
        if self.imaging not in ("process", "inline"):
            raise ScanPlanError(f"imaging={self.imaging!r} is not known; allowed: process, inline")
        if not Path(self.phantom_dir).is_dir():
            raise ScanPlanError(
                f"phantom_dir={self.phantom_dir} is not a folder (make one with `sonospine phantom make`)"
            )
        if self.gains_file is not None and not Path(self.gains_file).is_file():
            raise ScanPlanError(f"gains_file={self.gains_file} does not exist")
        if self.start_y_mm is not None and self.end_y_mm is not None and self.end_y_mm <= self.start_y_mm:
            raise ScanPlanError(
                f"end_y_mm={self.end_y_mm} must be cranial of start_y_mm={self.start_y_mm} "
                "(the scan runs from the waist to the neck)"
            )
