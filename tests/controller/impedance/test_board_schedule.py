"""The paper's board experiment (Section IV-A) with a learned gain schedule in the loop still meets its force bound.

The schedule is learned from simulated back-scan demonstrations and stretched onto the 6 s slide; its gains are
carried from the back scan's probe orientation onto the board's R_d (a gain in the probe's own axes keeps its
meaning), then written into the position and orientation tasks every tick through the tasks' ``set_impedance``.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.experiments.board import R_DESIRED, BoardConfig, BoardExperiment, BoardTick
from controller.impedance.back import ParametricBack
from controller.impedance.expert import SimulatedExpert
from controller.impedance.fit import fit_gains
from controller.impedance.gains import APPARENT_INERTIA_KG_M2, APPARENT_MASS_KG
from controller.impedance.schedule import GainSchedule

PAPER_FORCE_BOUND_N = 0.01  # "ε < 0.01 N" in both cases


class ScheduledBoard(BoardExperiment):
    """The board run with the motion tasks' impedance taken from a ``GainSchedule`` at every tick."""

    def __init__(self, config: BoardConfig, schedule: GainSchedule, R_board_from_demo: np.ndarray) -> None:
        super().__init__(config)
        self.schedule = schedule.for_duration(config.duration_s)
        self.buffer = self.schedule.buffer()
        self.R = R_board_from_demo
        self.applied_kp: list[float] = []

    def step(self) -> BoardTick:
        self.schedule.write_into(max(self.time_s, 0.0), self.buffer)
        R, b = self.R, self.buffer
        self.controller.position.set_impedance(R @ b.K_u_P @ R.T, R @ b.K_u_D @ R.T, APPARENT_MASS_KG)
        self.controller.orientation.set_impedance(R @ b.K_R_P @ R.T, R @ b.K_R_D @ R.T, APPARENT_INERTIA_KG_M2)
        self.applied_kp.append(float(np.trace(self.controller.position.K_P)))
        return super().step()


@pytest.fixture(scope="module")
def learned() -> tuple[GainSchedule, np.ndarray]:
    model = fit_gains(SimulatedExpert(back=ParametricBack(), seed=0).demonstrations(5))
    return model.schedule, R_DESIRED @ model.R_world_ref.T


@pytest.mark.slow
@pytest.mark.parametrize("reference", ["sine", "step"])
def test_board_with_learned_schedule_meets_the_force_bound(
    learned: tuple[GainSchedule, np.ndarray], reference: str
) -> None:
    schedule, R_map = learned
    run = ScheduledBoard(BoardConfig(reference=reference), schedule, R_map)
    result = run.run()
    assert result["completed"] and result["qp_failures"] == 0
    assert result["force_error_contact_max_n"] < PAPER_FORCE_BOUND_N
    assert result["force_error_ft_max_n"] < PAPER_FORCE_BOUND_N
    # The schedule really drove the loop: the position gains swept a good part of the learned range.
    applied = np.array(run.applied_kp)
    assert applied.max() > 1.5 * applied.min()
