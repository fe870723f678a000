"""``sonospine demo``: a full headless scan of the default scoliotic phantom; says where its results are."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:  # the command imports the control stack when it runs, not when the CLI starts
    from controller.scan.report import CurveRecord, ScanReport

app = typer.Typer()


@app.command()
def demo(out: Path = typer.Option(Path("out/demo"), help="Folder for the scan's report, images and frames.")) -> None:
    """Scan the default right-thoracic 30° phantom from the waist to the neck (simulation) and measure its curves."""
    from cli.scan import prepare_phantom, run_with_progress, scan_plan
    from controller.world.config import DEFAULT_PHANTOM_SPEC

    phantom_dir = prepare_phantom(DEFAULT_PHANTOM_SPEC, out)
    outcome = run_with_progress(scan_plan(phantom_dir, None, None, None, 3.0, "process"), phantom_dir, out)
    typer.echo(summary(outcome.report, out))


def _levels(curve: CurveRecord) -> str:
    return f" ({curve.levels[0]}–{curve.levels[-1]})" if curve.levels else ""


def _number(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def summary(report: ScanReport, out: Path) -> str:
    """What a person wants to read after a scan: outcome, force, tracking, curves, where the files are."""
    lines = [
        f"  {i + 1}. {c.convex}-convex {c.lower_mm:.0f}–{c.upper_mm:.0f} mm{_levels(c)}: "
        f"Cobb estimate {c.cobb_estimate_deg}°, SPA {c.spa_deg}°"
        for i, c in enumerate(report.curves)
    ]
    force, tracking, durations = report.force, report.tracking, report.durations
    return (
        f"Scan {report.state} in {durations.wall_s} s ({durations.real_time_factor}× real time); "
        f"{report.frames} frames.\n"
        f"Force: target {force.target_n} N, RMS error {_number(force.rms_error_n, 3)} N, "
        f"max {_number(force.max_abs_error_n, 3)} N; lateral tracking RMS {_number(tracking.lateral_rms_mm, 2)} mm.\n"
        "Curves (the default phantom's truth: right-convex T5–T12, Cobb 30°):\n" + "\n".join(lines) + "\n"
        f"Coronal image: {out / 'coronal_annotated.png'}\nReport:        {out / 'report.json'}\n"
        f"Force plot:    {out / 'force.png'}"
    )
