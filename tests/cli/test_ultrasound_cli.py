"""``sonospine bench ultrasound`` reports both image-formation models in one run; ``us render`` refuses a bad model."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app


def test_bench_ultrasound_prints_both_models_and_their_ratio() -> None:
    done = CliRunner().invoke(app, ["bench", "ultrasound", "--frames", "12"])
    assert done.exit_code == 0, done.output
    out = json.loads(done.output)
    legacy, physics = out["models"]["legacy"], out["models"]["physics"]
    for model in (legacy, physics):
        assert model["frames_per_s"] > 0 and model["median_ms"] > 0
    assert out["frames_per_s"] == legacy["frames_per_s"]
    assert abs(out["physics_over_legacy_rate"] - physics["frames_per_s"] / legacy["frames_per_s"]) < 0.01
    assert out["output_resolution"] == [640, 480] and out["physics_grid"]["lines"] == 320


def test_us_render_names_a_bad_model(tmp_path: Path) -> None:
    done = CliRunner().invoke(
        app, ["us", "render", "--phantom", str(tmp_path), "--pose", "L3", "--model", "ray", "--out", "x.png"]
    )
    assert done.exit_code == 2
    assert "model='ray'" in done.output and "legacy, physics" in done.output
