"""``ScanReport``: the one typed ``sonospine.report/1`` document of a scan, written by the scan job and its
recording, stored by the backend, read by the exports and the command line.

The scan side fills ``state`` … ``sensing``; the imaging (``models.curvature``) fills ``curves`` …
``imaging``. ``docs/scan/report.schema.json`` is generated from this model (``python -m controller.scan.report``)
and a test keeps the two equal. Reports of older versions of this schema (fields absent) still load.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

REPORT_SCHEMA = "sonospine.report/1"
SCHEMA_FILE = Path(__file__).resolve().parents[2] / "docs" / "scan" / "report.schema.json"


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid")

    @field_validator("*", mode="before")
    @classmethod
    def _finite_or_none(cls, value: Any) -> Any:
        """NaN and infinities (a statistic of no samples) are stored as null, as JSON has no NaN."""
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value


class ForceSummary(_Part):
    target_n: float
    rms_error_n: float | None = Field(None, description="sweep force error, RMS [N]")
    max_abs_error_n: float | None = Field(None, description="sweep force error, largest magnitude [N]")


class TrackingSummary(_Part):
    lateral_rms_mm: float | None = Field(None, description="detected offset of the spinous process, RMS [mm]")
    lateral_rms_truth_mm: float | None = Field(None, description="its true offset (simulation only: scoring)")
    detection_rate: float = Field(0.0, description="share of sweep frames with an accepted detection")


class Durations(_Part):
    sweep_s: float = 0.0
    total_s: float = 0.0
    wall_s: float | None = None
    real_time_factor: float | None = None


class TransitionRecord(_Part):
    time_s: float
    source: str
    target: str
    reason: str


class SafetyEventRecord(_Part):
    time_s: float
    rule: str
    verdict: Literal["warn", "hold", "stop", "continue"]
    value: float | None
    limit: float | None
    unit: str
    occurrences: int = 1


class SweepSummary(_Part):
    start_y_mm: float
    end_y_mm: float
    speed_mm_s: float


class RegionRecord(_Part):
    """The region as marked, and the scan frame S built from it (every position in the report is in S)."""

    start_world_m: tuple[float, float, float]
    end_world_m: tuple[float, float, float]
    start_level: str
    end_level: str
    marked_by: str
    T_world_scan: list[list[float]]  # (4, 4)


class SensingSummary(_Part):
    """What the scan knew the patient by: the depth camera's fit, the ultrasound source, the calibrations used."""

    camera: str
    surface_points: int
    surface_fit_rms_mm: float
    ultrasound_source: str
    ultrasound_frames: int
    ultrasound_rate_hz: float
    ultrasound_latency_ms: float | None = None
    probe_calibration_version: int
    image_lag_s: float
    pixel_spacing_mm: tuple[float, float]
    normal_correction_deg: float | None = Field(
        None, description="how far the contact turned the fitted back's normal, at the end of the sweep"
    )


class CobbEquivalentRecord(_Part):
    """The curve on the Cobb scale with its 95 % prediction interval (models.curvature.cobb_equivalent)."""

    deg: float
    ci95_deg: tuple[float, float]
    category: str = Field(description="not scoliosis (< 10°), mild (10–25°), moderate (25–45°), severe (> 45°)")
    categories_in_interval: list[str] = Field(default_factory=list)
    model: str = Field(description="with_tilts (Cobb estimate and SPA) or spa_only")


class CurveRecord(_Part):
    upper_mm: float
    lower_mm: float
    levels: list[str] | None = None  # end vertebrae, e.g. ["T5", "T12"], when identified
    convex: Literal["left", "right"]
    spa_deg: float | None
    cobb_estimate_deg: float | None = None
    spa_source: str | None = None
    cobb_equivalent: CobbEquivalentRecord | None = None

    @property
    def level_text(self) -> str:
        if self.levels:
            return "–".join(self.levels)
        return f"{self.upper_mm:.0f}–{self.lower_mm:.0f} mm"


class CoronalRecord(_Part):
    file: str
    pixel_spacing_mm: tuple[float, float]
    view: str
    orientation: str
    projection: dict[str, Any] = Field(default_factory=dict)


class CoverageGapRecord(_Part):
    from_mm: float
    to_mm: float
    levels: list[str] = Field(default_factory=list)


class CoverageRecord(_Part):
    """Which stretch of the spine was imaged with good detections (models.curvature.coverage)."""

    bin_mm: float
    start_mm: float
    covered: str = Field(description="one character a bin, caudal first: 1 covered, 0 not")
    share: float
    per_level: dict[str, float] = Field(default_factory=dict)
    gaps: list[CoverageGapRecord] = Field(default_factory=list)
    missing_levels: list[str] = Field(default_factory=list)
    rule: str = ""


class CompletenessRecord(_Part):
    """How much of the planned sweep the result rests on: the whole of it, a part (a scan stopped or aborted after
    the sweep began, measured on what was recorded), or nothing, with the reason (controller.scan.completeness)."""

    status: Literal["complete", "partial", "none"] = Field(
        description="complete: the planned sweep, measured; partial: measured on the part swept before the stop; "
        "none: no result could be made (reason)"
    )
    reason: str | None = Field(None, description="why the result is partial, or why there is none")
    planned_mm: float = Field(description="length of the planned sweep along S's y [mm]")
    swept_mm: float = Field(description="length swept before the end or the stop [mm]")
    share: float = Field(ge=0.0, le=1.0, description="swept_mm / planned_mm")
    levels_planned: list[str] = Field(default_factory=list, description="the marked region's levels, cranial first")
    levels_swept: list[str] = Field(default_factory=list, description="those the swept stretch reached")
    levels_method: str = Field("", description="how levels_swept was found")


class ImagingSummary(_Part):
    levels_identified: bool | None = None
    level_method: str | None = Field(None, description="how the levels were named (models.curvature.levels)")
    notes: list[str] = Field(default_factory=list)
    seconds: dict[str, float] = Field(default_factory=dict)
    error: str | None = Field(None, description="why no image could be made (too short or too poor a sweep)")


class ScanReport(_Part):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    schema_: Literal["sonospine.report/1"] = Field("sonospine.report/1", alias="schema")
    state: str
    stop_reason: str | None = None
    force: ForceSummary
    tracking: TrackingSummary
    frames: int
    durations: Durations
    transitions: list[TransitionRecord] = Field(default_factory=list)
    safety_events: list[SafetyEventRecord] = Field(default_factory=list)
    qp_failures: int = 0
    sweep: SweepSummary
    tick_sections_median_us: dict[str, float] = Field(default_factory=dict)
    plan: dict[str, Any] = Field(default_factory=dict)
    artifacts: dict[str, str] = Field(default_factory=dict)
    region: RegionRecord | None = None
    sensing: SensingSummary | None = None
    robot: dict[str, Any] | None = Field(None, description="the robot it ran on: kind, name, address")
    # imaging (models.curvature)
    curves: list[CurveRecord] = Field(default_factory=list)
    max_cobb_estimate_deg: float | None = None
    coronal: CoronalRecord | None = None
    imaging: ImagingSummary | None = None
    coverage: CoverageRecord | None = None
    completeness: CompletenessRecord | None = Field(None, description="absent in reports written before it")

    @property
    def is_partial(self) -> bool:
        return self.completeness is not None and self.completeness.status == "partial"

    @property
    def has_result(self) -> bool:
        """False only when the report says no result could be made; reports older than ``completeness`` have one."""
        return self.completeness is None or self.completeness.status != "none"

    def to_json(self) -> dict[str, Any]:
        document: dict[str, Any] = self.model_dump(mode="json", by_alias=True)
        return document


def json_schema() -> dict[str, Any]:
    schema = ScanReport.model_json_schema(by_alias=True)
    schema["$id"] = REPORT_SCHEMA
    schema["title"] = "SonoSpine scan report (sonospine.report/1)"
    return schema


if __name__ == "__main__":  # regenerate docs/scan/report.schema.json
    SCHEMA_FILE.write_text(json.dumps(json_schema(), indent=2) + "\n")
    print(SCHEMA_FILE)
