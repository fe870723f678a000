"""``sonospine eval population``: bad requests refused at once; a small population on a local Ray writes each
phantom's result as it ends, resumes without scanning again, and its table agrees with the per-phantom files."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # nothing listens there once the socket is closed


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--count", "0", "--seed", "1"], "count=0 is not allowed"),
        (["--count", "-4", "--seed", "1"], "count=-4 is not allowed"),
        (["--count", "2", "--seed", "1.5"], "seed='1.5' is not allowed"),
        (["--count", "2", "--seed", "-1"], "seed=-1 is not allowed"),
    ],
)
def test_bad_requests_are_refused_before_anything_starts(tmp_path: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(app, ["eval", "population", *args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and message in result.output
    assert not (tmp_path / "out").exists()


def test_a_ray_address_that_does_not_answer_is_a_clear_error(tmp_path: Path) -> None:
    address = f"127.0.0.1:{_closed_port()}"
    result = CliRunner().invoke(
        app, ["eval", "population", "--count", "2", "--seed", "1", "--out", str(tmp_path / "out"), "--address", address]
    )
    assert result.exit_code == 2 and f"the Ray cluster at {address} does not answer" in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.timeout(3600)  # one closed-loop scan: about a minute on a quiet machine, much longer on a loaded one
def test_a_small_population_on_local_ray_resumes_and_its_table_matches_the_results(tmp_path: Path) -> None:
    out = tmp_path / "population"
    request = ["eval", "population", "--seed", "31", "--count", "1", "--out", str(out), "--speed", "6"]
    first = CliRunner().invoke(app, [*request, "--workers", "1"])
    assert first.exit_code == 0, first.output
    results = sorted((out / "phantoms").glob("*/result.json"))
    assert len(results) == 1
    kept = results[0].stat().st_mtime_ns
    (out / "summary.json").unlink()  # the rerun writes it again, from the stored result alone
    resumed = CliRunner().invoke(app, [*request, "--workers", "1"])
    assert resumed.exit_code == 0, resumed.output
    results = sorted((out / "phantoms").glob("*/result.json"))
    assert len(results) == 1 and results[0].stat().st_mtime_ns == kept  # the phantom was not scanned again
    documents = [json.loads(p.read_text()) for p in results]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["phantoms"] == 1 and summary["completed"] == sum(d["state"] == "done" for d in documents)
    assert summary["overall"]["curves"] == sum(len(d["curves"]) for d in documents)
    found = [c for d in documents for c in d["curves"] if c["measured_spa_deg"] is not None]
    assert summary["overall"]["spa"]["n"] == len(found)
    if found:
        mad = sum(abs(c["measured_spa_deg"] - c["true_spa_deg"]) for c in found) / len(found)
        assert summary["overall"]["spa"]["mad_deg"] == pytest.approx(mad)
        assert (out / "bland_altman.png").stat().st_size > 10_000 and (out / "measured_vs_true.png").is_file()
    assert "| all | " in (out / "table.md").read_text()
    for d in documents:  # the scan's small files come back beside the result, its frames are not kept
        folder = out / "phantoms" / d["phantom"]
        assert (folder / "report.json").is_file() and not (folder / "frames").exists()


def test_rescore_scores_a_run_again_beside_it_and_never_over_it(tmp_path: Path) -> None:
    fixture = Path(__file__).parents[1] / "controller" / "evaluation" / "fixtures" / "pop2026-0001-single"
    run = tmp_path / "run"
    shutil.copytree(fixture, run / "phantoms" / fixture.name, ignore=shutil.ignore_patterns("truth.json"))
    refused = CliRunner().invoke(app, ["eval", "rescore", str(run), "--out", str(run)])
    assert refused.exit_code == 2 and "is the run itself" in refused.output
    result = CliRunner().invoke(app, ["eval", "rescore", str(run), "--out", str(tmp_path / "rescored")])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "rescored" / "summary.json").read_text())
    assert summary["overall"]["curves"] == 3 and summary["overall"]["extra_significant"] == 0
    assert [g["curves"] for g in summary["by_role"]] == [1, 2]  # the spec's T9-L3, the compensatory two
    kept = json.loads((run / "phantoms" / fixture.name / "result.json").read_text())
    assert len(kept["extra_curves"]) == 2  # the run's own result is untouched
