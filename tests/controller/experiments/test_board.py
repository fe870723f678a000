"""The paper's board simulation (Section IV-A) reproduced: the issue's bounds, on both references at μ = 0.1."""

from __future__ import annotations

import pytest

from controller.errors import ConfigError, UnknownChoice
from controller.experiments.board import BoardConfig, BoardExperiment


@pytest.mark.slow
@pytest.mark.parametrize("reference", ["sine", "step"])
def test_board_meets_the_force_position_and_orientation_bounds(reference: str) -> None:
    metrics = BoardExperiment(BoardConfig(reference=reference, friction_mu=0.1)).run()
    assert metrics["completed"]
    assert metrics["force_error_contact_max_n"] < 0.01  # the paper's figure, by the independent witness
    assert metrics["force_error_contact_rms_n"] < 0.002
    assert metrics["force_error_ft_max_n"] < 0.01
    assert metrics["position_rms_mm"] < 1.0
    assert metrics["orientation_error_max_deg"] < 0.5
    assert metrics["qp_failures"] == 0


@pytest.mark.slow
def test_high_friction_stays_bounded() -> None:
    metrics = BoardExperiment(BoardConfig(reference="sine", friction_mu=0.5, duration_s=3.0)).run()
    assert metrics["force_error_contact_max_n"] < 0.03
    assert metrics["qp_failures"] == 0


def test_bad_input_is_refused_before_anything_moves() -> None:
    with pytest.raises(UnknownChoice, match="allowed: sine, step"):
        BoardConfig(reference="ramp")
    with pytest.raises(ConfigError, match=">= 0 N"):
        BoardConfig(reference="step", force_n=-2.0)
    with pytest.raises(ConfigError, match="above the configured ceiling of 25 N"):
        BoardConfig(reference="step", force_n=40.0)
    with pytest.raises(ConfigError, match="above the configured ceiling"):
        BoardConfig(reference="sine", force_n=22.0)  # 22 + 5 N peak
    with pytest.raises(ConfigError, match="friction"):
        BoardExperiment(BoardConfig(friction_mu=-1.0)).start()


def test_a_slide_off_the_board_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"1.00 m\) is not allowed; at most 0.41 m"):
        BoardConfig(duration_s=20.0, speed_m_s=0.05)
