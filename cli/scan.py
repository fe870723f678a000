"""``sonospine scan``: a whole autonomous scan, headless in simulation, with a progress bar."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.progress import BarColumn, TextColumn, TimeElapsedColumn

from cli.progress import progress_bar
from controller.errors import ControllerError
from controller.limits import BMI_KG_M2, SCAN_FORCE_N
from controller.world.config import DEFAULT_PHANTOM_SPEC

if TYPE_CHECKING:
    from controller.job import JobTick
    from controller.scan.plan import ScanPlan
    from controller.scan.run import ScanOutcome

bench = typer.Typer()

app = typer.Typer()


def prepare_phantom(spec_path: Path, out: Path) -> Path:
    """Validate the spec and build the phantom into ``out/phantom``: the patient on the simulated table."""
    from models.phantom import build_phantom, load_spec

    phantom_dir = out / "phantom"
    build_phantom(load_spec(spec_path)).save(phantom_dir)
    return phantom_dir


def scan_plan(
    phantom_dir: Path, force: float | None, bmi: float | None, gains: Path | None, speed: float, imaging: str
) -> ScanPlan:
    """The plan of a headless scan; without ``--force`` the force comes from the BMI presets, and without ``--bmi``
    the BMI is the simulated patient's (what the patient record would say)."""
    from controller.scan.plan import ScanPlan, ScanPlanError, force_for_bmi
    from models.phantom import load_phantom

    if force is not None and bmi is not None:
        raise ScanPlanError("give either --force or --bmi, not both")
    if force is None:
        force = force_for_bmi(bmi if bmi is not None else load_phantom(phantom_dir).spec.bmi)
    return ScanPlan(target_force_n=force, gains_file=gains, speed_mm_s=speed, imaging=imaging)  # type: ignore[arg-type]


def run_with_progress(plan: ScanPlan, phantom_dir: Path, out: Path) -> ScanOutcome:
    """The scan on the simulated table (depth camera, simulated technician and scanner), with a progress bar."""
    from controller.scan.run import run_scan
    from controller.world import WorldConfig
    from controller.world.parts import sim_scan_parts
    from controller.world.sim_world import SimWorld

    world = SimWorld(WorldConfig(phantom_dir=phantom_dir, rendering=plan.imaging))
    with progress_bar(
        TextColumn("{task.fields[state]:>9}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}% of the spine"),
        TextColumn("F={task.fields[force]:5.2f} N"),
        TimeElapsedColumn(),
    ) as bar:
        task = bar.add_task("scan", total=1.0, state="start", force=0.0)

        def on_tick(tick: JobTick) -> None:
            bar.update(task, completed=tick.values["progress"], state=tick.state, force=tick.force_n or 0.0)

        return run_scan(plan, lambda: sim_scan_parts(world), out, on_progress=on_tick)


@app.command()
def scan(
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec (sonospine.phantom/1 JSON)."),
    # The same ranges the API and the worker's plan use (controller.limits): refused here, before anything runs.
    force: float | None = typer.Option(
        None,
        min=SCAN_FORCE_N.low,
        max=SCAN_FORCE_N.high,
        help=f"Target contact force [N] ({SCAN_FORCE_N.describe()}).",
    ),
    bmi: float | None = typer.Option(
        None,
        min=BMI_KG_M2.low,
        max=BMI_KG_M2.high,
        help=f"Choose the force from the BMI presets instead ({BMI_KG_M2.describe()}; default: the phantom's BMI).",
    ),
    gains: Path | None = typer.Option(None, help="Approved gains file (sonospine.gains/1); default gains if omitted."),
    speed: float = typer.Option(
        3.0,
        "--speed",
        help="Sweep speed [mm/s] (≤ 6: with the lateral corrections 20 % under the 10 mm/s cap near the patient).",
    ),
    imaging: str = typer.Option("process", help="process (rendering/detection on the second core) or inline."),
    out: Path = typer.Option(Path("out/scan"), help="Folder for report.json, coronal.png, frames, telemetry."),
) -> None:
    """Scan a simulated patient from the waist to the neck and measure the spine's curves."""
    from models.errors import ModelsError

    try:
        phantom_dir = prepare_phantom(phantom, out)
        plan = scan_plan(phantom_dir, force, bmi, gains, speed, imaging)
        outcome = run_with_progress(plan, phantom_dir, out)
    except (ControllerError, ModelsError) as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    shown = outcome.report.to_json()
    typer.echo(
        json.dumps({k: shown[k] for k in ("state", "curves", "max_cobb_estimate_deg", "force", "tracking")}, indent=2)
    )
    typer.echo(f"report: {out / 'report.json'}\ncoronal image: {out / 'coronal_annotated.png'}")


@bench.command("scan")
def bench_scan(
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec."),
    out: Path = typer.Option(Path("out/bench-scan"), help="Scratch folder."),
) -> None:
    """Wall-clock speed of a full T1–L5 scan at 3 mm/s against real time (target ≥ 3×)."""
    import os
    import shutil
    import tempfile

    out.mkdir(parents=True, exist_ok=True)
    run = Path(tempfile.mkdtemp(prefix="run-", dir=out))  # a scan's folder is written once; each run gets its own
    load_before = os.getloadavg()[0]
    try:
        phantom_dir = prepare_phantom(phantom, run)
        plan = scan_plan(phantom_dir, None, None, None, 3.0, "process")
        outcome = run_with_progress(plan, phantom_dir, run)
    finally:
        shutil.rmtree(run, ignore_errors=True)
    report = outcome.report
    typer.echo(
        json.dumps(
            {
                "simulated_s": round(outcome.simulated_s, 2),
                "wall_s": round(outcome.wall_s, 2),
                "real_time_factor": round(outcome.real_time_factor, 2),
                "sweep_mm": report.sweep.end_y_mm - report.sweep.start_y_mm,
                "frames": report.frames,
                "tick_sections_median_us": report.tick_sections_median_us,
                "imaging_seconds": report.imaging.seconds if report.imaging is not None else None,
                "cpus": os.cpu_count(),
                "load_average_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
            },
            indent=2,
        )
    )
