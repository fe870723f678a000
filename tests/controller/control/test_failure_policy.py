"""QP failure: hold (gravity compensation, braking, keep pressing), then stop. Never a silent zero torque."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import QpFailurePolicy
from controller.dynamics import ArmModel
from controller.errors import ConfigError, QpError
from controller.experiments.board import BoardConfig, BoardExperiment
from controller.qp import ContactModel


def test_hold_compensates_gravity_and_keeps_the_contact_force(arm_model: ArmModel) -> None:
    q, dq = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3]), np.zeros(6)
    arm_model.update(q, dq)
    policy = QpFailurePolicy(max_hold_ticks=3)
    contact = ContactModel.normal()
    decision = policy.on_failure(QpError("x"), arm_model, q, dq, contact, np.array([10.0]))
    expected = arm_model.gravity_torque(q) - arm_model.state.J_local.T @ (contact.B_c @ [10.0])
    np.testing.assert_allclose(decision.action.tau_nm, expected, atol=1e-9)
    assert np.abs(decision.action.tau_nm).max() > 1.0
    assert not decision.stop


def test_hold_brakes_a_moving_arm(arm_model: ArmModel) -> None:
    q, dq = np.array([0.1, -0.3, -0.9, 0.2, -0.4, 0.3]), np.full(6, 0.2)
    arm_model.update(q, dq)
    decision = QpFailurePolicy().on_failure(QpError("x"), arm_model, q, dq, ContactModel.free(), np.zeros(0))
    assert np.all(np.sign(decision.action.ddq_rad_s2) == -1)


def test_stop_after_n_consecutive_failures_and_success_resets(arm_model: ArmModel) -> None:
    q, dq = np.zeros(6), np.zeros(6)
    arm_model.update(q, dq)
    policy = QpFailurePolicy(max_hold_ticks=3)
    args = (arm_model, q, dq, ContactModel.free(), np.zeros(0))
    assert [policy.on_failure(QpError("x"), *args).stop for _ in range(2)] == [False, False]
    policy.on_success()
    stops = [policy.on_failure(QpError("x"), *args).stop for _ in range(3)]
    assert stops == [False, False, True]
    assert policy.total_failures == 5
    with pytest.raises(ConfigError):
        QpFailurePolicy(max_hold_ticks=0)


def test_unsolvable_qp_in_the_running_board_experiment_holds_then_stops() -> None:
    """Fault injection: from t = 1 s the force bound is made contradictory; the run must hold, then stop."""
    experiment = BoardExperiment(BoardConfig(reference="step", duration_s=2.0))
    experiment.start()
    try:
        while not experiment.done:
            if experiment.time_s >= 1.0:
                problem = experiment.controller.builder.problem
                problem.lb[6], problem.ub[6] = 5.0, 1.0  # an empty force interval: no u satisfies (11b)
            experiment.step()
    finally:
        experiment.close()
    result = experiment.result()
    assert experiment.qp_failures == experiment.failure_policy.max_hold_ticks
    assert not result["completed"] and "infeasible" in str(result["stop_reason"])
    held = np.asarray(experiment.trace.force_contact_n[-experiment.qp_failures :])
    assert held.min() > 10.0  # still pressing while holding: no drop
