"""A finished scan as a one-page PDF report for the patient's record (matplotlib's PDF backend, A4).

What it shows: the patient and the scan (who, when, force and its source, job, outcome), and then either the
measurement (a ``sonospine.report/1``: the coronal image with each curve's end levels drawn, the curves table,
the largest Cobb estimate, force and tracking during the sweep) or, for a job that measures no curvature (the
board experiment), that it measured none and the job's own metrics. A scan stopped after its sweep began and
measured on what it recorded carries a red PARTIAL statement (the share of the planned sweep, the levels it
reached, why it stopped); a scan job that ended without a result says why none could be made. Safety events and
errors close the page.
"""

from __future__ import annotations

import datetime as dt
import io
from typing import Any

import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from PIL import Image
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.tables import FINAL_SCAN_STATES, Patient, Scan, ScanEventKind
from backend.errors import Conflict
from backend.exports.report import REPORT_SCHEMA, ScanReport, completeness_statement, parse_report
from backend.services import reviews, scans
from backend.services.reviews import Verification

A4_IN = (8.27, 11.69)
CURVE_COLORS = ("#d4a000", "#008fb3", "#c2185b")
ANNOTATED_CORONAL = "coronal_annotated.png"


def _fmt(value: Any, digits: int = 1, unit: str = "") -> str:
    if not isinstance(value, int | float) or not np.isfinite(value):
        return "—"
    return f"{value:.{digits}f}{' ' + unit if unit else ''}"


def _when(value: dt.datetime | None) -> str:
    return value.strftime("%Y-%m-%d %H:%M UTC") if value else "—"


def _header_lines(patient: Patient, scan: Scan) -> list[tuple[str, str]]:
    outcome = scan.state.value + (f" — {scan.abort_reason}" if scan.abort_reason else "")
    return [
        ("Patient", f"{patient.family_name}, {patient.given_name}   MRN {patient.mrn}"),
        ("Born / sex", f"{patient.birth_date.isoformat()} / {patient.sex.value}"),
        ("Height / weight / BMI", f"{patient.height_cm:g} cm / {patient.weight_kg:g} kg / {patient.bmi:.1f} kg/m²"),
        ("Scan", f"#{scan.id}, job '{scan.job}', started {_when(scan.started_at)}, ended {_when(scan.ended_at)}"),
        ("Contact force", f"{scan.target_force_n:g} N ({scan.force_source.value})"),
        ("Outcome", outcome),
    ]


PRELIMINARY_COLOR = "#a4161a"
SCAN_JOB = "scan"  # the job that measures curvature (controller.scan.recording); the others measure none


def no_result_text(scan: Scan, report: ScanReport | None) -> str:
    """Why a scan job made no result: the imaging's own reason, or the worker's end without a report."""
    if report is not None and report.completeness is not None and report.completeness.reason:
        return f"NO RESULT could be made: {report.completeness.reason}."
    why = scan.abort_reason or "no reason recorded"
    return (
        f"NO RESULT could be made: the scan ended without a report ({why}). What it recorded is kept with the scan "
        "(its files are listed on the scan's page)."
    )


def review_lines(review: Verification | None) -> tuple[str, list[str]]:
    """The report's status line and the lines under it: who read it and when, what they concluded, and why it
    was amended. A report nobody signed says so in red at the top of the page."""
    if review is None:
        return "PRELIMINARY — not yet read and signed by a clinician", []
    when = _when(review.signed_at)
    if review.status.value == "amended":
        status = f"AMENDED (version {review.version}) — signed by {review.signed_by_name} on {when}"
        lines = [f"Reason for the amendment: {review.amendment_reason}"]
    else:
        status = f"FINAL — read and signed by {review.signed_by_name} on {when}"
        lines = []
    if review.conclusion:
        lines.insert(0, f"Reading: {review.conclusion}")
    return status, lines


def _row_of(report: ScanReport, rows: int, y_mm: float) -> float | None:
    """Image row of patient height ``y_mm`` (cranial at the top), as the console draws it; None if unknown."""
    if report.coronal is None:
        return None
    c = report.coronal.projection
    origin, spacing = c.get("origin_mm"), c.get("pixel_spacing_mm")
    if isinstance(origin, list) and len(origin) == 2 and isinstance(spacing, int | float) and spacing > 0:
        return rows - 1 - (y_mm - float(origin[1])) / float(spacing)
    return None


def _coronal(
    fig: Figure, rect: tuple[float, float, float, float], png: bytes, report: ScanReport, *, draw_curves: bool
) -> None:
    ax = fig.add_axes(rect)
    image = np.asarray(Image.open(io.BytesIO(png)).convert("L"))
    ax.imshow(image, cmap="gray", interpolation="nearest")
    ax.set_axis_off()
    rows, cols = image.shape
    shape = report.coronal.projection.get("shape_yx") if report.coronal is not None else None
    drawable = isinstance(shape, list) and tuple(shape) == (rows, cols)  # the stored image is the projection itself
    for k, curve in enumerate(report.curves if drawable and draw_curves else []):
        color = CURVE_COLORS[k % len(CURVE_COLORS)]
        top, bottom = _row_of(report, rows, curve.upper_mm), _row_of(report, rows, curve.lower_mm)
        if top is None or bottom is None:
            continue
        for y in (top, bottom):
            ax.axhline(y, color=color, linestyle="--", linewidth=1.2)
        x = cols - 6 if curve.convex == "right" else 6
        ax.plot([x, x], [top, bottom], color=color, linewidth=2.5)
        ax.text(
            cols / 2,
            min(top, bottom) - 4,
            f"{curve.level_text}  Cobb {_fmt(curve.cobb_estimate_deg, 1, '°')}",
            color=color,
            ha="center",
            va="bottom",
            fontsize=7,
            bbox={"facecolor": "black", "alpha": 0.5, "pad": 1, "lw": 0},
        )
    ax.set_title("Coronal projection (cranial at the top)", fontsize=9)


def _measurement_text(report: ScanReport) -> list[str]:
    lines = [f"Largest Cobb estimate: {_fmt(report.max_cobb_estimate_deg, 1, '°')}", ""]
    if not report.curves:
        lines.append("No curve found.")
    for k, curve in enumerate(report.curves, start=1):
        lines.append(f"Curve {k}: {curve.level_text}, convex {curve.convex}")
        lines.append(f"  SPA {_fmt(curve.spa_deg, 1, '°')}, Cobb estimate {_fmt(curve.cobb_estimate_deg, 1, '°')}")
        if curve.cobb_equivalent is not None:
            eq = curve.cobb_equivalent
            lines.append(
                f"  Cobb-equivalent {eq.deg:.1f}° (95 % {eq.ci95_deg[0]:.1f}–{eq.ci95_deg[1]:.1f}°), {eq.category}"
            )
    gaps = report.coverage.gaps if report.coverage is not None else []
    if gaps:
        lines.append(
            "Coverage gaps (no good detections): "
            + "; ".join(
                f"{g.from_mm:.0f}–{g.to_mm:.0f} mm" + (f" ({', '.join(g.levels)})" if g.levels else "") for g in gaps
            )
        )
    force, tracking = report.force, report.tracking
    lines += [
        "",
        "During the sweep:",
        f"  target force {_fmt(force.target_n, 1, 'N')}",
        f"  force error RMS {_fmt(force.rms_error_n, 2, 'N')}, max {_fmt(force.max_abs_error_n, 2, 'N')}",
        f"  lateral tracking RMS {_fmt(tracking.lateral_rms_mm, 2, 'mm')}",
        f"  ultrasound frames {report.frames}",
    ]
    return lines


def _job_metrics(result: dict[str, Any]) -> list[str]:
    numbers = [(k, v) for k, v in result.items() if isinstance(v, int | float) and not isinstance(v, bool)]
    return [f"{k.replace('_', ' ')}: {v:.4g}" for k, v in numbers[:18]]


def build_pdf(
    patient: Patient,
    scan: Scan,
    png: bytes | None,
    *,
    curves_drawn: bool = False,
    review: Verification | None = None,
) -> bytes:
    """The page; ``curves_drawn``: ``png`` already shows the curves (the job's annotated image), add none;
    ``review``: the signed version of the report (None: preliminary, which the page says at its top)."""
    fig = Figure(figsize=A4_IN)
    fig.text(0.07, 0.955, "SonoSpine — scoliosis ultrasound scan report", fontsize=15, weight="bold")
    status, review_text = review_lines(review)
    fig.text(0.07, 0.935, status, fontsize=9.5, weight="bold", color=PRELIMINARY_COLOR if review is None else "black")
    y = 0.912
    for label, value in _header_lines(patient, scan):
        fig.text(0.07, y, label, fontsize=9, weight="bold")
        fig.text(0.30, y, value, fontsize=9)
        y -= 0.019
    if review_text:
        fig.text(0.07, y, "\n".join(review_text), fontsize=8.5, va="top", wrap=True)
    measured = scan.report is not None and scan.report.get("schema") == REPORT_SCHEMA
    report = parse_report(scan.id, scan.report) if measured else None
    top = y - 0.004 - 0.013 * len(review_text)  # under the header and the reading, above the image's title
    if report is not None and report.is_partial and report.completeness is not None:
        statement = completeness_statement(report.completeness)
        fig.text(0.07, top, statement, fontsize=8.5, weight="bold", color=PRELIMINARY_COLOR, va="top", wrap=True)
    if report is not None and not report.has_result:
        fig.text(0.07, top, no_result_text(scan, report), fontsize=9, weight="bold", va="top", wrap=True)
    elif report is not None:
        if png is not None:
            _coronal(fig, (0.07, 0.28, 0.45, 0.46), png, report, draw_curves=not curves_drawn)
        else:
            fig.text(0.07, 0.55, "No coronal image was stored.", fontsize=9)
        fig.text(0.55, 0.74, "\n".join(_measurement_text(report)), fontsize=8.5, va="top", wrap=True)
    elif scan.job == SCAN_JOB:
        fig.text(0.07, top, no_result_text(scan, None), fontsize=9, weight="bold", va="top", wrap=True)
    else:
        text = [f"This scan ran the '{scan.job}' job, which measures no curvature: no coronal image, no angles.", ""]
        text += _job_metrics(scan.report or {}) or ["The scan ended without a report."]
        fig.text(0.07, 0.78, "\n".join(text), fontsize=8.5, va="top")
    events = [e for e in scan.events if e.kind in (ScanEventKind.safety, ScanEventKind.error)]
    lines = [f"{_when(e.at)}  {e.kind.value}: {e.message}" for e in events[:12]] or ["None."]
    fig.text(0.07, 0.25, "Safety events", fontsize=10, weight="bold")
    fig.text(0.07, 0.235, "\n".join(lines), fontsize=8, va="top")
    fig.text(0.07, 0.03, f"Generated {_when(dt.datetime.now(dt.UTC))} by SonoSpine from scan #{scan.id}.", fontsize=7)
    buffer = io.BytesIO()
    with PdfPages(buffer, metadata={"Title": f"SonoSpine scan {scan.id}", "Creator": "SonoSpine"}) as pdf:
        pdf.savefig(fig)
    return buffer.getvalue()


def export_scan_pdf(db: Session, store: ArtifactStore, scan_id: int) -> bytes:
    """The report of a scan that has ended (``done`` or ``aborted``); ``Conflict`` while it is still running."""
    scan = scans.load(db, scan_id, with_details=True)
    if scan.state not in FINAL_SCAN_STATES:
        raise Conflict(f"scan {scan_id} is {scan.state.value}; the PDF report is made once it has ended")
    patient = db.get(Patient, scan.patient_id)
    assert patient is not None  # foreign key
    by_name = {a.name: a for a in scan.artifacts}
    annotated = by_name.get(ANNOTATED_CORONAL)  # the measurement's own drawing of the curves, when there is one
    coronal = annotated or by_name.get("coronal.png")
    png = store.read(coronal.relpath) if coronal is not None else None
    return build_pdf(patient, scan, png, curves_drawn=annotated is not None, review=reviews.verification(db, scan_id))
