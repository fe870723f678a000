"""docker-compose.yml: PostgreSQL plus the app, migrations before the app starts, no default secrets."""

from __future__ import annotations

from pathlib import Path

import yaml

COMPOSE = Path(__file__).resolve().parents[2] / "docker-compose.yml"


def test_migrations_run_before_the_app_starts() -> None:
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    assert services["migrate"]["command"] == ["sonospine", "db", "upgrade"]
    assert services["migrate"]["depends_on"]["db"]["condition"] == "service_healthy"
    assert services["app"]["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
    assert "--no-migrate" in services["app"]["command"]  # the app itself never makes the schema
    assert services["app"]["environment"]["SONOSPINE_DATABASE_URL"].startswith("postgresql+psycopg://")


def test_no_default_secret_is_shipped() -> None:
    text = COMPOSE.read_text()
    assert "${POSTGRES_PASSWORD:?" in text and "${SONOSPINE_SECRET_KEY:?" in text
    services = yaml.safe_load(text)["services"]
    assert services["db"]["environment"]["POSTGRES_PASSWORD"].startswith("${")
