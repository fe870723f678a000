"""The command line: db upgrade/current, users create-admin (once, no default password), serve --demo, bench output."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("SONOSPINE_DATABASE_URL", url)
    monkeypatch.setenv("SONOSPINE_DATA_DIR", str(tmp_path / "data"))
    return url


def test_db_upgrade_then_create_the_first_admin_once(env: str) -> None:
    runner = CliRunner()
    upgraded = runner.invoke(app, ["db", "upgrade"])
    assert upgraded.exit_code == 0, upgraded.output
    assert json.loads(upgraded.output)["revision"] == json.loads(runner.invoke(app, ["db", "current"]).output)["head"]
    created = runner.invoke(
        app, ["users", "create-admin", "--username", "chief", "--password-stdin"], input="a long admin password\n"
    )
    assert created.exit_code == 0, created.output
    assert json.loads(created.output.strip().splitlines()[-1])["role"] == "admin"
    again = runner.invoke(
        app, ["users", "create-admin", "--username", "other", "--password-stdin"], input="a long admin password\n"
    )
    assert again.exit_code == 1 and "users exist already" in again.output
    short = runner.invoke(app, ["users", "create", "nurse", "--role", "clinician", "--password-stdin"], input="short\n")
    assert short.exit_code != 0


def test_serve_demo_puts_the_default_phantom_on_the_sim_table_unless_told_otherwise(tmp_path: Path) -> None:
    from backend.settings import Settings, WorkerSettings
    from cli.serve import _demo_patient_on_the_sim_table
    from controller.worker.rig import scan_job

    settings = Settings(data_dir=tmp_path / "data")
    _demo_patient_on_the_sim_table(settings)
    phantom_dir = Path(settings.worker.job_params["phantom_dir"])
    assert settings.worker.scan_job == "scan"
    assert json.loads((phantom_dir / "truth.json").read_text())["curves"]
    # What the backend hands the job at start, plus the demo's job parameters, is a valid scan plan.
    job = scan_job({**settings.worker.job_params, "scan_id": 1, "target_force_n": 10.0})
    assert job.plan.target_force_n == 10.0 and job.robot_record == {"kind": "sim", "name": "sim", "address": None}

    board = Settings(data_dir=tmp_path / "other", worker=WorkerSettings(scan_job="board"))
    _demo_patient_on_the_sim_table(board)
    assert board.worker.job_params == {} and not (tmp_path / "other" / "demo").exists()


def test_a_benchmark_prints_parseable_json_on_stdout_and_its_bar_on_stderr() -> None:
    import subprocess
    import sys

    sonospine = Path(sys.executable).parent / "sonospine"
    done = subprocess.run(
        [str(sonospine), "bench", "controller", "--ticks", "1000"], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)  # the whole of stdout: no progress bar mixed in
    assert result["ticks"] == result["task_path_ticks"] == 1000
    assert "bench controller" in done.stderr
