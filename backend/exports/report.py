"""Reading a scan's stored ``report.json`` for the exports: the one typed ``ScanReport`` the job writes
(``controller.scan.report``, schema ``sonospine.report/1``), and what the exports derive from it.

A report the model does not accept (another job's, e.g. a board experiment's, or one that breaks the schema) is
a 409 naming why: the exports never guess at fields.
"""

from __future__ import annotations

import io
from typing import Any

from PIL import Image
from pydantic import ValidationError

from backend.errors import Conflict
from controller.scan.report import REPORT_SCHEMA, CompletenessRecord, CurveRecord, ScanReport

__all__ = [
    "REPORT_SCHEMA",
    "CurveRecord",
    "ScanReport",
    "completeness_statement",
    "parse_report",
    "png_pixel_spacing_mm",
    "report_pixel_spacing_mm",
]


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
        first = e.errors()[0]
        where = ".".join(str(part) for part in first["loc"])
        raise Conflict(f"scan {scan_id}'s report does not follow {REPORT_SCHEMA}: {where}: {first['msg']}") from e


def completeness_statement(completeness: CompletenessRecord) -> str:
    """One sentence for the exports: what a partial result covers, or why there is none."""
    if completeness.status == "complete":
        return "Complete sweep."
    levels = (
        f", levels {completeness.levels_swept[0]} to {completeness.levels_swept[-1]} (estimated from the marks)"
        if completeness.levels_swept
        else ""
    )
    if completeness.status == "partial":
        return f"PARTIAL RESULT: {completeness.share:.0%} of the planned sweep{levels}; {completeness.reason}."
    return f"NO RESULT: {completeness.reason}."


def report_pixel_spacing_mm(report: ScanReport) -> tuple[float, float] | None:
    """(row, column) spacing of the coronal image [mm], if the report states it."""
    if report.coronal is None:
        return None
    row_mm, col_mm = report.coronal.pixel_spacing_mm
    return (row_mm, col_mm) if row_mm > 0 and col_mm > 0 else None


def png_pixel_spacing_mm(png: bytes) -> tuple[float, float] | None:
    """Spacing from the PNG's pHYs chunk (pixels per metre), which Pillow reports as dpi."""
    with Image.open(io.BytesIO(png)) as image:
        dpi = image.info.get("dpi")
    if not dpi or not all(isinstance(d, int | float) and d > 0 for d in dpi):
        return None
    return 25.4 / float(dpi[1]), 25.4 / float(dpi[0])
