"""``sonospine robots calibration add|list``: a technician stores the file ``sonospine calibrate`` wrote in the
robot's record, on the configured database directly (as ``sonospine users``), through the same service as the API."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

app = typer.Typer(help="Robots in the console's database.", no_args_is_help=True)
calibration = typer.Typer(help="A robot's stored, versioned calibrations.", no_args_is_help=True)
app.add_typer(calibration, name="calibration")


def _sessions() -> Any:
    from backend.db.engine import make_engine, make_session_factory
    from backend.settings import Settings

    return make_session_factory(make_engine(Settings().resolved_database_url))


def _read(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise typer.BadParameter(f"{path}: {e}", param_hint="FILE") from e


@calibration.command("add")
def add(
    robot: str = typer.Argument(..., help="The robot's name, as the console lists it."),
    file: Path = typer.Argument(
        ..., help="A sonospine.calibration/1 file (e.g. out/calibration/probe_calibration.json)."
    ),
    by: str = typer.Option(..., "--by", help="Your account (admin or technician): the record names who submitted it."),
) -> None:
    """Store FILE as the robot's next calibration version; its scans use it from now on. Refused, with nothing
    stored, when FILE is another robot's, out of range, or the robot is scanning or teaching."""
    from backend.errors import BackendError
    from backend.services import calibrations, robots

    document = _read(file)
    with _sessions()() as db:
        try:
            stored = calibrations.submit(
                db, robots.load_by_name(db, robot).id, document, calibrations.submitter(db, by)
            )
        except BackendError as e:
            typer.echo(f"error: {e.message}", err=True)
            raise typer.Exit(1) from e
    typer.echo(json.dumps(stored.summary.model_dump(mode="json") | {"robot": robot, "id": stored.id}))


@calibration.command("list")
def list_(robot: str = typer.Argument(..., help="The robot's name.")) -> None:
    """The robot's calibration history, newest first, one JSON summary a line."""
    from backend.errors import BackendError
    from backend.services import calibrations, robots

    with _sessions()() as db:
        try:
            page = calibrations.history(db, robots.load_by_name(db, robot).id, kind=None, limit=500, offset=0)
        except BackendError as e:
            typer.echo(f"error: {e.message}", err=True)
            raise typer.Exit(1) from e
    for item in page.items:
        line = item.summary.model_dump(mode="json") | {
            "submitted_at": item.created_at.isoformat(),
            "by": item.created_by,
        }
        typer.echo(json.dumps(line))
