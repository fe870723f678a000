"""``sonospine demo``: the README's main job."""

from __future__ import annotations

from pathlib import Path

import typer

from backend.cli.app import app


@app.command()
def demo(out: Path = typer.Option(Path("out/demo"), help="Folder for the plots and metrics.")) -> None:
    """Run the main job and say where its results are."""
    typer.echo(f"demo: nothing to run yet; results would go to {out}")
