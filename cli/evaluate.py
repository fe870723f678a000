"""``sonospine eval``: evaluations against ground truth (the only command-line readers of a phantom's truth)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="Evaluations against ground truth.", no_args_is_help=True)


@app.command("scans")
def eval_scans(
    out: Path = typer.Option(Path("out/eval-scans"), help="Folder for each phantom's scan and evaluation.json."),
    speed: float = typer.Option(3.0, "--speed", help="Sweep speed [mm/s]."),
) -> None:
    """Full scans of the held-out phantom set; measured SPA/Cobb against truth, force and tracking, as JSON."""
    from controller.scan.evaluate import evaluate_set

    document = evaluate_set(out, speed_mm_s=speed, on_phantom=lambda name: typer.echo(f"scanning {name} ...", err=True))
    typer.echo(json.dumps(document["summary"], indent=2))
    typer.echo(f"details: {out / 'evaluation.json'}", err=True)


@app.command("population")
def eval_population(
    count: int = typer.Option(..., "--count", help="Phantoms to draw from the documented population (1–100,000)."),
    seed: str = typer.Option(..., "--seed", help="Population seed (an integer >= 0); phantom i is the same for any N."),
    out: Path = typer.Option(..., "--out", help="Folder for each phantom's result, the summary, table and plots."),
    address: str | None = typer.Option(None, "--address", help="A running Ray cluster (HOST:PORT); default: local."),
    workers: int | None = typer.Option(None, "--workers", help="Local Ray only: parallel scans (default: cores)."),
    speed: float = typer.Option(3.0, "--speed", help="Sweep speed [mm/s]."),
    keep_frames: bool = typer.Option(False, "--keep-frames", help="Keep every scan's frames (0.3–0.5 GB each)."),
) -> None:
    """Closed-loop scans of N simulated patients on Ray, scored against truth: bias, MAD, Bland–Altman limits,
    ICC(2,1), the share within 5°, missed and extra curves, overall and by curve type and severity (JSON)."""
    from cli.progress import progress_bar
    from controller.evaluation.errors import EvaluationError
    from controller.evaluation.phantom_scan import ScanSettings
    from controller.evaluation.runner import PopulationRequest, run_population

    try:
        seed_value = int(seed)
    except ValueError:
        typer.echo(f"error: seed={seed!r} is not allowed; the seed must be an integer >= 0", err=True)
        raise typer.Exit(2) from None
    try:
        request = PopulationRequest(
            count, seed_value, out, address=address, workers=workers, scan=ScanSettings(speed, keep_frames)
        )
        with progress_bar() as bar:
            task = bar.add_task("population scans", total=count)

            def advance(done: int, total: int, result: dict | None) -> None:
                label = "population scans" if result is None else f"{result['phantom']}: {result['state']}"
                bar.update(task, completed=done, total=total, description=label)

            report = run_population(request, on_progress=advance)
    except EvaluationError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    typer.echo(json.dumps(report.to_json(), indent=2))
    typer.echo(
        f"table: {out / 'table.md'}; plots: {out / 'bland_altman.png'}, {out / 'measured_vs_true.png'}", err=True
    )
