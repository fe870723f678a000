"""`sonospine demos record --sim`, `gains fit`, `gains plot`: the commands a technician runs."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app

runner = CliRunner()


def test_record_fit_plot(tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    result = runner.invoke(app, ["demos", "record", "--sim", "--kinematic", "--count", "5", "--out", str(demos)])
    assert result.exit_code == 0, result.output
    assert len(list(demos.glob("*.demo.json"))) == 5
    gains = tmp_path / "gains.json"
    result = runner.invoke(app, ["gains", "fit", str(demos), "--components", "4", "--out", str(gains)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output[result.output.index("{") :])
    assert summary["demonstrations"] == 5 and summary["K_u_P_eigen_n_per_m"][1] <= 2000.0 + 1e-6
    assert json.loads(gains.read_text())["schema"] == "sonospine.gains/1"
    figure = tmp_path / "fig.png"
    result = runner.invoke(app, ["gains", "plot", str(gains), "--out", str(figure)])
    assert result.exit_code == 0, result.output
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_exits_with_a_message_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "few"
    result = runner.invoke(app, ["demos", "record", "--sim", "--kinematic", "--count", "2", "--out", str(out)])
    assert result.exit_code == 2
    assert "at least 4" in result.output
    assert not out.exists()
    gains = tmp_path / "gains.json"
    result = runner.invoke(app, ["gains", "fit", str(tmp_path), "--out", str(gains)])
    assert result.exit_code == 2 and "no demonstration files" in result.output
    assert not gains.exists()
