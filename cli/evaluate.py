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
    from controller.evaluation.scans import evaluate_set

    document = evaluate_set(out, speed_mm_s=speed, on_phantom=lambda name: typer.echo(f"scanning {name} ...", err=True))
    typer.echo(json.dumps(document["summary"], indent=2))
    typer.echo(f"details: {out / 'evaluation.json'}", err=True)
