"""``sonospine sim xarm-double``: bad options are refused with the field, the value and what is allowed, before
anything starts (the command's serving is tested through the drivers in tests/controller/robots/xarm)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from cli.app import app


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--physics-dt-s", "0.1", "double.physics_dt_s=0.1; allowed (0, 0.005] s"),
        ("--report-hz", "0", "double.report_hz=0.0; allowed 1–250 Hz"),
        ("--feedback-latency-s", "1", "double.feedback_latency_s=1.0; allowed 0–0.1 s"),
        ("--port", "70000", "double.port=70000; allowed 0–65535"),
    ],
)
def test_bad_options_are_refused(option: str, value: str, says: str) -> None:
    result = CliRunner().invoke(app, ["sim", "xarm-double", option, value, "--duration-s", "0.1"])
    assert result.exit_code == 2
    assert says in result.output
