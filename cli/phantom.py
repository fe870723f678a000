"""``sonospine phantom make|example``: build a patient phantom folder from a ``sonospine.phantom/1`` spec."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from models.errors import ModelsError
from models.phantom.spec import EXAMPLE_SPEC

app = typer.Typer(help="Patient phantoms: scoliotic spine, soft tissue, skin, ground truth.", no_args_is_help=True)


@app.command("make")
def make(
    spec_path: Path = typer.Argument(..., help="Phantom spec (JSON, schema sonospine.phantom/1)."),
    out: Path = typer.Option(..., "--out", help="Folder to write spec.json, truth.json, skin.obj, bones.obj, ..."),
) -> None:
    """Validate the spec, build the phantom and write its folder; prints a JSON summary."""
    from models.phantom import build_phantom, load_spec

    try:
        phantom = build_phantom(load_spec(spec_path))
    except (ModelsError, OSError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    phantom.save(out)
    truth = phantom.truth.to_json()
    typer.echo(
        json.dumps(
            {
                "out": str(out),
                "name": phantom.spec.name,
                "levels": [lv["name"] for lv in truth["levels"]],
                "curves": truth["curves"],
                "contact": truth["contact"],
                "files": sorted(p.name for p in Path(out).iterdir()),
            },
            indent=2,
        )
    )


@app.command("example")
def example() -> None:
    """Print an example spec (pipe it to a file and edit it)."""
    typer.echo(json.dumps(EXAMPLE_SPEC, indent=2))
