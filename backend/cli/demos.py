"""``sonospine demos record``: record kinesthetic demonstrations (now: the simulated expert)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from backend.cli.app import app
from controller.impedance.errors import ImpedanceError

demos_app = typer.Typer(help="Kinesthetic demonstrations (sonospine.demo/1 files).", no_args_is_help=True)
app.add_typer(demos_app, name="demos")


@demos_app.command("record")
def record(
    out: Path = typer.Option(..., "--out", help="Folder for the *.demo.json files."),
    sim: bool = typer.Option(False, "--sim", help="Demonstrate with the simulated expert (the only source yet)."),
    count: int = typer.Option(5, "--count", help="How many demonstrations (paper: M = 5)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated expert: the same seed gives the same demos."),
    kinematic: bool = typer.Option(
        False, "--kinematic", help="Sample the expert's hand pose directly instead of the simulated arm in teach mode."
    ),
) -> None:
    """Record M demonstrations along a back and write them; prints a JSON summary."""
    from controller.impedance.demonstration import save_demonstrations
    from controller.impedance.expert import SimulatedExpert

    if not sim:
        typer.echo("error: only --sim recording exists yet (a real arm's teach mode is not wired)", err=True)
        raise typer.Exit(code=2)
    expert = SimulatedExpert(seed=seed)
    demos = []
    with typer.progressbar(range(count), label="demonstrating") as bar:
        for m in bar:
            demos.append(expert.demonstration(m))
    try:
        paths = save_demonstrations(demos, out)
    except ImpedanceError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from exc
    summary = {
        "out": str(out),
        "files": [p.name for p in paths],
        "durations_s": [d.duration_s for d in demos],
        "sample_rate_hz": demos[0].sample_rate_hz if demos else None,
        "seed": seed,
    }
    typer.echo(json.dumps(summary, indent=2))
