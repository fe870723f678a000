"""``sonospine demos record``: record kinesthetic demonstrations (now: the simulated expert)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from controller.impedance.errors import ImpedanceError

app = typer.Typer(help="Kinesthetic demonstrations (sonospine.demo/1 files).", no_args_is_help=True)


def _back(back: str, phantom_dir: Path | None) -> tuple[Any, str]:
    from controller.impedance.back import ParametricBack, PhantomBack, default_phantom_back

    if back == "parametric":
        return ParametricBack(), "parametric-back"
    if back != "phantom":
        typer.echo(f"error: --back={back!r}; allowed: phantom, parametric", err=True)
        raise typer.Exit(code=2)
    if phantom_dir is None:
        surface = default_phantom_back()
    else:
        from models.phantom import load_phantom

        surface = PhantomBack(load_phantom(phantom_dir))
    return surface, str(surface.phantom.spec.name)


@app.command("record")
def record(
    out: Path = typer.Option(..., "--out", help="Folder for the *.demo.json files."),
    sim: bool = typer.Option(
        False, "--sim", help="The simulated expert guides the simulated arm in teach mode (the only source yet)."
    ),
    count: int = typer.Option(5, "--count", help="How many demonstrations (paper: M = 5)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated expert: the same seed gives the same demos."),
    back: str = typer.Option("phantom", help="Back to scan: 'phantom' (models.phantom) or 'parametric'."),
    phantom_dir: Path | None = typer.Option(
        None, help="A phantom folder (`sonospine phantom make`); default built in."
    ),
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
    surface, phantom_name = _back(back, phantom_dir)
    expert = SimulatedExpert(back=surface, seed=seed)
    demos = []
    if kinematic:
        with typer.progressbar(range(count), label="demonstrating (kinematic)") as bar:
            for m in bar:
                demos.append(expert.demonstration(m, phantom=phantom_name))
    else:
        from controller.impedance.teach import SimTeachSession, back_scene, record_sim_demonstration

        scene = back_scene(surface, expert.T_world_P)
        scene.robot.connect()
        try:
            session = SimTeachSession(scene.robot, scene.model)
            with typer.progressbar(range(count), label="demonstrating (teach mode, PyBullet)") as bar:
                for m in bar:
                    demos.append(record_sim_demonstration(session, expert, m, phantom_name=phantom_name))
        except ImpedanceError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from exc
        finally:
            scene.robot.disconnect()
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
        "phantom": phantom_name,
        "seed": seed,
        "mode": "kinematic" if kinematic else "teach",
    }
    typer.echo(json.dumps(summary, indent=2))
