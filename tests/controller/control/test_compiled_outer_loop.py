"""The controller's compiled outer loop against its task-by-task path: same torques, same task state."""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import pytest

from controller.control import ForceMotionController
from controller.control.controller import ControlOutput
from controller.dynamics import ArmModel
from controller.experiments.board import BoardConfig, BoardExperiment
from controller.qp import ContactModel
from controller.robots.base import Observation
from controller.tasks import References

Tick = tuple[Observation, References, float]


def _recorded_board_ticks(contact_model: str, ticks: int) -> tuple[BoardExperiment, list[Tick]]:
    experiment = BoardExperiment(BoardConfig(reference="sine", contact_model=contact_model))  # type: ignore[arg-type]
    experiment.start()
    recorded: list[Tick] = []
    step = experiment.controller.step

    def record(obs: Observation, ref: References, dt_s: float) -> ControlOutput:
        recorded.append((obs, copy.deepcopy(ref), dt_s))
        return step(obs, ref, dt_s)

    experiment.controller.step = record  # type: ignore[method-assign]
    try:
        while not experiment.done and len(recorded) < ticks:
            experiment.step()
    finally:
        experiment.close()
    return experiment, recorded


def _controller(experiment: BoardExperiment, compiled: bool) -> ForceMotionController:
    model = ArmModel(base_xyz_m=experiment.config.base_xyz_m)
    return ForceMotionController(model, experiment.controller.contact, experiment.config.controller, compiled=compiled)


def _assert_same_tick(
    compiled: ForceMotionController, tasks: ForceMotionController, a: ControlOutput, b: ControlOutput
) -> None:
    np.testing.assert_allclose(a.action.tau_nm, b.action.tau_nm, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.action.ddq_rad_s2, b.action.ddq_rad_s2, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.force_measured, b.force_measured, rtol=0, atol=1e-10)
    np.testing.assert_allclose(compiled.force.measured, tasks.force.measured, rtol=0, atol=1e-10)
    np.testing.assert_allclose(compiled.force.integral_ns, tasks.force.integral_ns, rtol=0, atol=1e-12)


def _change_gains(controller: ForceMotionController) -> None:
    """What the scan job's impedance schedule does between ticks, and more."""
    controller.position.set_impedance(np.diag([800.0, 600.0, 400.0]), np.diag([80.0, 60.0, 40.0]), 2.0)
    controller.orientation.set_impedance(np.diag([3.0, 2.0, 1.0]), np.diag([0.3, 0.2, 0.1]), 0.01)
    controller.posture.kp_per_s2 = 5.0
    controller.force.kp, controller.force.ki_per_s = 0.5, 20.0


@pytest.mark.parametrize("contact_model", ["normal", "face"])
def test_compiled_and_task_paths_command_the_same_torques(contact_model: str) -> None:
    experiment, recorded = _recorded_board_ticks(contact_model, ticks=900)
    compiled, tasks, unchanged = (_controller(experiment, c) for c in (True, False, True))
    for i, (obs, ref, dt_s) in enumerate(recorded):
        if i == 600:  # gains changed at runtime must be read by both paths
            _change_gains(compiled)
            _change_gains(tasks)
        out, expected = compiled.step(obs, ref, dt_s), tasks.step(obs, ref, dt_s)
        before = unchanged.step(obs, ref, dt_s)
        _assert_same_tick(compiled, tasks, out, expected)
    assert not np.allclose(out.action.tau_nm, before.action.tau_nm, rtol=0, atol=1e-6)


def test_both_paths_agree_across_a_contact_switch() -> None:
    experiment, recorded = _recorded_board_ticks("normal", ticks=300)
    compiled, tasks = _controller(experiment, True), _controller(experiment, False)
    for i, (obs, ref, dt_s) in enumerate(recorded):
        if i in (100, 200):  # free for a while (the approach), then back in contact with cleared integrators
            contact = ContactModel.free() if i == 100 else experiment.controller.contact
            compiled.set_contact(contact)
            tasks.set_contact(contact)
        if compiled.contact.n_c == 0:
            ref = copy.copy(ref)
            ref.force_n = np.zeros(0)
        _assert_same_tick(compiled, tasks, compiled.step(obs, ref, dt_s), tasks.step(obs, ref, dt_s))
    assert compiled.force.integral_ns.shape == (1,)


def test_a_short_board_run_is_the_same_on_both_paths() -> None:
    torques: dict[bool, list[np.ndarray]] = {}
    metrics: dict[bool, dict[str, float | int | str | bool]] = {}
    for compiled in (True, False):
        experiment = BoardExperiment(BoardConfig(reference="step", duration_s=1.0))
        experiment.start()
        experiment.controller.compiled = compiled
        torques[compiled] = []
        step = experiment.controller.step

        def record(
            obs: Observation,
            ref: References,
            dt_s: float,
            step: Callable[[Observation, References, float], ControlOutput] = step,
            into: list[np.ndarray] = torques[compiled],
        ) -> ControlOutput:
            out = step(obs, ref, dt_s)
            into.append(out.action.tau_nm.copy())
            return out

        experiment.controller.step = record  # type: ignore[method-assign]
        metrics[compiled] = experiment.run()
    assert len(torques[True]) == len(torques[False]) > 1000
    np.testing.assert_allclose(np.array(torques[True]), np.array(torques[False]), rtol=0, atol=1e-10)
    for name, value in metrics[False].items():
        if isinstance(value, float) and "time" not in name:
            assert metrics[True][name] == pytest.approx(value, rel=0, abs=1e-9), name
