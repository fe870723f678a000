"""``sonospine serve``: the console's server (uvicorn) on the configured database."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import typer

app = typer.Typer()


if TYPE_CHECKING:
    from backend.settings import Settings


def _check_storage(settings: Settings) -> None:
    """The data folders can be written, said in one sentence if not (before anything is created in them)."""
    from sqlalchemy import make_url

    from backend.storage import StorageError, check_writable

    folders = [(settings.data_dir, "data folder"), (settings.resolved_artifact_dir, "artifact folder")]
    url = make_url(settings.resolved_database_url)
    if url.get_backend_name() == "sqlite" and url.database and url.database != ":memory:":
        folders.append((Path(url.database).expanduser().parent, "database folder"))
    try:
        for folder, what in folders:
            check_writable(folder, what)
    except StorageError as e:
        typer.echo(f"error: {e.message}", err=True)
        raise typer.Exit(2) from None


@app.command()
def serve(
    host: str = typer.Option("127.0.0.1", help="Interface to listen on (0.0.0.0 only behind a firewall/proxy)."),
    port: int = typer.Option(8000, min=1, max=65535),
    demo: bool = typer.Option(False, "--demo", help="Seed a demo patient, presets, a gains model and the sim robot."),
    settings_file: Path | None = typer.Option(None, "--settings", help="TOML settings file (SONOSPINE_* env wins)."),
    migrate_db: bool = typer.Option(True, "--migrate/--no-migrate", help="Upgrade the schema to head first."),
    log_level: str = typer.Option("info", help="uvicorn log level"),
) -> None:
    """Start the API (and the console pages, when installed) on http://HOST:PORT."""
    import uvicorn

    from backend.api.app import build_state, create_app
    from backend.db import migrate
    from backend.db.engine import session_scope
    from backend.services import users
    from backend.services.seed import seed_demo
    from backend.settings import SETTINGS_FILE_ENV, Settings

    if settings_file is not None:
        os.environ[SETTINGS_FILE_ENV] = str(settings_file)
    settings = Settings()
    _check_storage(settings)
    if demo:
        _demo_patient_on_the_sim_table(settings)
    state = build_state(settings)
    if migrate_db:
        migrate.upgrade(state.engine)
    if demo:
        with session_scope(state.sessions) as db:
            seeded = seed_demo(db, state.store, ceiling_n=settings.force_ceiling_n)
        typer.echo(f"demo data: patient {seeded.patient_id}, robot {seeded.robot_id}, gains {seeded.gain_model_id}")
    with state.sessions() as db:
        needs_admin = users.count(db, people_only=True) == 0
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{port}"
    typer.echo(f"SonoSpine on {url}  (database: {state.engine.url.render_as_string(hide_password=True)})")
    if needs_admin:
        typer.echo(
            "\nNo users yet, and there is no default password. Create the first admin:\n"
            f"  in the console:  {url}/setup?token={state.setup_token}\n"
            f"  over the API:    POST {url}/api/v1/setup/admin  with setup_token={state.setup_token}\n"
            "  or in a shell:   sonospine users create-admin\n"
        )
    uvicorn.run(create_app(state=state), host=host, port=port, log_level=log_level)


def _demo_patient_on_the_sim_table(settings: Settings) -> None:
    """The simulated robot scans a phantom: build the default one once, and let scans run the full scan job on it.

    Settings given explicitly (``SONOSPINE_WORKER__JOB_PARAMS`` with a ``phantom_dir``) win."""
    from cli.scan import DEFAULT_PHANTOM_SPEC, prepare_phantom

    worker = settings.worker
    if worker.scan_job != "scan" or "phantom_dir" in worker.job_params:
        return
    folder = settings.data_dir / "demo"
    if not (folder / "phantom" / "truth.json").is_file():
        typer.echo(f"building the demo phantom (right-thoracic 30°) in {folder / 'phantom'}")
        prepare_phantom(DEFAULT_PHANTOM_SPEC, folder)
    worker.job_params = {**worker.job_params, "phantom_dir": str(folder / "phantom")}
