"""``sonospine robots calibration add|list``: a technician stores the file ``sonospine calibrate`` wrote in the
robot's record; ``sonospine robots slicer``: switches the robot's 3D Slicer stream on or off. Both on the configured
database directly (as ``sonospine users``), through the same services as the API."""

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


@app.command("slicer")
def slicer(
    robot: str = typer.Argument(..., help="The robot's name, as the console lists it."),
    on: bool | None = typer.Option(None, "--on/--off", help="Stream the robot's scans to 3D Slicer, or not."),
    port: int | None = typer.Option(None, "--port", help="TCP port Slicer connects to (1024–65535)."),
    host: str | None = typer.Option(None, "--host", help="Address to listen on (default 127.0.0.1, loopback)."),
    allow_remote: bool | None = typer.Option(
        None,
        "--allow-remote/--loopback-only",
        help="Allow a non-loopback host: OpenIGTLink has no authentication and a patient's images leave the machine.",
    ),
    by: str | None = typer.Option(None, "--by", help="Your account (admin or technician), to make a change."),
) -> None:
    """Show the robot's 3D Slicer stream setting, or change it (--on/--off, --port, --host, --allow-remote) as
    ``--by``; what is not given stays as it is. Refused, with nothing changed, while the robot scans or teaches."""
    from pydantic import ValidationError

    from backend.errors import BackendError
    from backend.schemas.robots import RobotUpdate
    from backend.services import robots

    given = {"enabled": on, "port": port, "host": host, "allow_remote": allow_remote}
    changes = {k: v for k, v in given.items() if v is not None}
    with _sessions()() as db:
        try:
            record = robots.load_by_name(db, robot)
            current = robots.public(db, record).slicer_stream
            if changes:
                if by is None:
                    raise typer.BadParameter("name your account to make a change", param_hint="--by")
                update = RobotUpdate.model_validate({"slicer_stream": current.model_dump() | changes})
                current = robots.update(db, record.id, update, robots.editor(db, by)).slicer_stream
        except ValidationError as e:
            typer.echo(f"error: {_refusal(e)}", err=True)
            raise typer.Exit(1) from e
        except BackendError as e:
            typer.echo(f"error: {e.message}", err=True)
            raise typer.Exit(1) from e
    typer.echo(json.dumps({"robot": robot, "slicer_stream": current.model_dump()}))


def _refusal(error: Any) -> str:
    """A refused setting as the API words it: the field, what is allowed, the value given."""
    parts = []
    for e in error.errors():
        field = ".".join(str(p) for p in e["loc"])
        parts.append(f"{field}: {str(e['msg']).removeprefix('Value error, ')} (got {e['input']!r})")
    return "; ".join(parts)
