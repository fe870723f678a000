"""``sonospine db``: schema migrations (alembic) on the configured database."""

from __future__ import annotations

import json

import typer

app = typer.Typer(help="Database schema: upgrade, downgrade, current revision.", no_args_is_help=True)


def _engine():  # type: ignore[no-untyped-def]
    from backend.db.engine import make_engine
    from backend.settings import Settings

    return make_engine(Settings().resolved_database_url)


@app.command()
def upgrade(revision: str = typer.Argument("head")) -> None:
    """Migrate the database (SONOSPINE_DATABASE_URL, else the SQLite default) up to REVISION."""
    from backend.db import migrate

    engine = _engine()
    migrate.upgrade(engine, revision)
    typer.echo(
        json.dumps(
            {"database": engine.url.render_as_string(hide_password=True), "revision": migrate.current_revision(engine)}
        )
    )


@app.command()
def downgrade(revision: str = typer.Argument(..., help="target revision, e.g. base")) -> None:
    """Migrate down to REVISION (``base`` removes every table: all data is lost)."""
    from backend.db import migrate

    engine = _engine()
    migrate.downgrade(engine, revision)
    typer.echo(json.dumps({"revision": migrate.current_revision(engine)}))


@app.command()
def current() -> None:
    """Print the database's revision and the code's head revision."""
    from backend.db import migrate

    engine = _engine()
    typer.echo(json.dumps({"revision": migrate.current_revision(engine), "head": migrate.head_revision()}))
