"""`sonospine detector eval|train`: the world options refuse bad values before anything is rendered."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from models.detector import DEFAULT_WEIGHTS, PHYSICS_V2_WEIGHTS

runner = CliRunner()


def test_eval_refuses_an_unknown_world_or_condition() -> None:
    result = runner.invoke(app, ["detector", "eval", "--world", "ct"])
    assert result.exit_code == 2 and "world='ct'" in result.output and "legacy, physics" in result.output
    result = runner.invoke(app, ["detector", "eval", "--condition", "foggy"])
    assert result.exit_code == 2 and "foggy" in result.output and "normal, degraded" in result.output


def test_train_refuses_a_bad_share_and_missing_init_weights(tmp_path: Path) -> None:
    out = tmp_path / "w.pt"
    result = runner.invoke(app, ["detector", "train", "--randomise", "--physics-share", "1.5", "--out", str(out)])
    assert result.exit_code == 2 and "physics_share=1.5" in result.output
    result = runner.invoke(app, ["detector", "train", "--init", str(tmp_path / "none.pt"), "--out", str(out)])
    assert result.exit_code == 2 and "do not exist" in result.output
    assert not out.exists()


def test_eval_compares_several_weights_on_the_same_physics_frames() -> None:
    args = ["detector", "eval", "--world", "physics", "--phantoms", "1", "--frames-per-phantom", "4", "--threads", "1"]
    result = runner.invoke(app, [*args, "--weights", str(DEFAULT_WEIGHTS), "--weights", str(PHYSICS_V2_WEIGHTS)])
    assert result.exit_code == 0, result.output
    runs = json.loads(result.output[result.output.index("[") :])
    assert [r["weights"] for r in runs] == [str(DEFAULT_WEIGHTS), str(PHYSICS_V2_WEIGHTS)]
    assert runs[0]["world"] == "physics" and runs[0]["frames"] == runs[1]["frames"] == 4
    assert runs[0]["present_frames"] == runs[1]["present_frames"]
