"""``sonospine users``: accounts from the command line (the first admin, integration clients)."""

from __future__ import annotations

import json
import sys

import typer

app = typer.Typer(help="User accounts.", no_args_is_help=True)


def _password(password_stdin: bool) -> str:
    if password_stdin:
        return sys.stdin.readline().rstrip("\n")
    return str(typer.prompt("password", hide_input=True, confirmation_prompt=True))


def _create(username: str, role: str, full_name: str, password: str, *, first_admin: bool) -> None:
    from pydantic import ValidationError

    from backend.db.engine import make_engine, make_session_factory, serialize_writes
    from backend.db.tables import Role
    from backend.errors import BackendError
    from backend.schemas.users import UserCreate
    from backend.services import users
    from backend.services.password_policy import PasswordPolicy
    from backend.settings import Settings

    try:
        body = UserCreate(username=username, password=password, full_name=full_name, role=Role(role))
    except (ValidationError, ValueError) as e:
        raise typer.BadParameter(str(e)) from e
    settings = Settings()
    sessions = make_session_factory(make_engine(settings.resolved_database_url))
    policy = PasswordPolicy(settings.auth.password_min_length, settings.auth.password_min_score)
    with sessions() as db:
        try:
            if first_admin:
                serialize_writes(db, "first-admin")
                if users.count(db, people_only=True) > 0:
                    typer.echo("users exist already; sign in as an admin and create accounts there", err=True)
                    raise typer.Exit(1)
            user = users.create(db, body, by=None, policy=policy)
        except BackendError as e:
            typer.echo(e.message, err=True)
            raise typer.Exit(1) from e
    typer.echo(json.dumps({"id": user.id, "username": user.username, "role": user.role.value}))


@app.command("create-admin")
def create_admin(
    username: str = typer.Option("admin", prompt=True),
    full_name: str = typer.Option("Administrator"),
    password_stdin: bool = typer.Option(False, "--password-stdin", help="Read the password from stdin."),
) -> None:
    """Create the first admin of an empty database (refused once any person has an account)."""
    _create(username, "admin", full_name, _password(password_stdin), first_admin=True)


@app.command("create")
def create(
    username: str = typer.Argument(...),
    role: str = typer.Option(..., help="admin | clinician | technician | integration"),
    full_name: str = typer.Option("—"),
    password_stdin: bool = typer.Option(False, "--password-stdin", help="Read the password from stdin."),
) -> None:
    """Create an account directly in the database (for automation; the API is the usual way)."""
    _create(username, role, full_name, _password(password_stdin), first_admin=False)
