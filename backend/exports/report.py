"""Reading a scan's ``report.json`` (schema ``sonospine.report/1``, written by the scan job) for the exports.

The report is stored exactly as the job gave it; this model reads the fields the exports need and ignores the
rest, so a report can grow without breaking them.
"""

from __future__ import annotations

import io
from typing import Any, Literal

from PIL import Image
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from backend.errors import Conflict

REPORT_SCHEMA = "sonospine.report/1"


class CobbEquivalent(BaseModel):
    """The curve's Cobb-equivalent with its 95 % interval and clinical category (models.curvature.cobb_equivalent)."""

    model_config = ConfigDict(extra="allow")

    deg: float
    ci95_deg: tuple[float, float]
    category: str


class Curve(BaseModel):
    model_config = ConfigDict(extra="allow")

    upper_mm: float
    lower_mm: float
    levels: list[str] | str | None = None  # end vertebrae, e.g. ["T5", "T12"], when identified
    convex: Literal["left", "right"]
    spa_deg: float
    cobb_estimate_deg: float
    cobb_equivalent: CobbEquivalent | None = None

    @property
    def level_list(self) -> list[str]:
        if isinstance(self.levels, list):
            return [str(v) for v in self.levels]
        return []

    @property
    def level_text(self) -> str:
        if isinstance(self.levels, list) and self.levels:
            return "–".join(self.levels)
        if isinstance(self.levels, str) and self.levels:
            return self.levels
        return f"{self.upper_mm:.0f}–{self.lower_mm:.0f} mm"


class Completeness(BaseModel):
    """How much of the planned sweep the result rests on (controller.scan.completeness)."""

    model_config = ConfigDict(extra="allow")

    status: Literal["complete", "partial", "none"]
    reason: str | None = None
    share: float = 1.0
    levels_swept: list[str] = Field(default_factory=list)
    levels_planned: list[str] = Field(default_factory=list)

    def statement(self) -> str:
        """One sentence for the exports: what a partial result covers, or why there is none."""
        if self.status == "complete":
            return "Complete sweep."
        levels = (
            f", levels {self.levels_swept[0]} to {self.levels_swept[-1]} (estimated from the marks)"
            if self.levels_swept
            else ""
        )
        if self.status == "partial":
            return f"PARTIAL RESULT: {self.share:.0%} of the planned sweep{levels}; {self.reason}."
        return f"NO RESULT: {self.reason}."


class ScanReport(BaseModel):
    model_config = ConfigDict(extra="allow", populate_by_name=True)

    schema_: Literal["sonospine.report/1"] = Field(alias="schema")
    curves: list[Curve] = Field(default_factory=list)
    max_cobb_estimate_deg: float | None = None
    coronal: dict[str, Any] = Field(default_factory=dict)
    artifacts: dict[str, Any] = Field(default_factory=dict)
    completeness: Completeness | None = None  # absent in reports written before it: a whole sweep

    @property
    def is_partial(self) -> bool:
        return self.completeness is not None and self.completeness.status == "partial"

    @property
    def has_result(self) -> bool:
        return self.completeness is None or self.completeness.status != "none"

    def pixel_spacing_mm(self) -> tuple[float, float] | None:
        """(row, column) spacing of the coronal image [mm], if the report states it."""
        value = self.coronal.get("pixel_spacing_mm", getattr(self, "coronal_pixel_spacing_mm", None))
        if isinstance(value, int | float) and value > 0:
            return float(value), float(value)
        if isinstance(value, list) and len(value) == 2 and all(isinstance(v, int | float) and v > 0 for v in value):
            return float(value[0]), float(value[1])
        return None


def parse_report(scan_id: int, report: dict[str, Any] | None) -> ScanReport:
    if report is None:
        raise Conflict(f"scan {scan_id} has no report yet; exports need a finished scan")
    if report.get("schema") != REPORT_SCHEMA:
        raise Conflict(
            f"scan {scan_id}'s report has schema {report.get('schema')!r}, not {REPORT_SCHEMA!r} "
            "(e.g. a board experiment); it has no curvature to export"
        )
    try:
        return ScanReport.model_validate(report)
    except ValidationError as e:
        raise Conflict(f"scan {scan_id}'s report does not follow {REPORT_SCHEMA}: {e.errors()[0]['msg']}") from e


def png_pixel_spacing_mm(png: bytes) -> tuple[float, float] | None:
    """Spacing from the PNG's pHYs chunk (pixels per metre), which Pillow reports as dpi."""
    with Image.open(io.BytesIO(png)) as image:
        dpi = image.info.get("dpi")
    if not dpi or not all(isinstance(d, int | float) and d > 0 for d in dpi):
        return None
    return 25.4 / float(dpi[1]), 25.4 / float(dpi[0])
