"""``sonospine bench controller``: the cost of one controller tick on the board run, against the paper's path.

A tick is what the real-time loop pays for control: dynamics (one pinocchio pass), the outer loop, building
the QP and solving it. It is timed inside the running board experiment (the simulator step in between keeps the
caches as cold as in the real loop), over both references, in the same process for the fast path, the outer loop
task by task (``compiled=False``) and the paper's path (``qpsolvers.solve_qp(..., solver="osqp")``) so that their
ratios are meaningful on a noisy machine.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import time
from collections.abc import Callable

import numpy as np

from controller.control import ControllerConfig, ForceMotionController
from controller.dynamics import ArmModel
from controller.errors import QpError
from controller.experiments.board import BoardConfig, BoardExperiment


def _timed_ticks(solver: str, min_ticks: int, on_tick: Callable[[], None] | None, compiled: bool = True) -> list[float]:
    samples: list[float] = []
    references = ("sine", "step")
    run = 0
    while len(samples) < min_ticks:
        config = BoardConfig(reference=references[run % 2], controller=ControllerConfig(solver=solver))
        experiment = BoardExperiment(config)
        experiment.start()
        experiment.controller.compiled = compiled
        step = experiment.controller.step

        def timed(*args: object, step: Callable[..., object] = step) -> object:
            t0 = time.perf_counter()
            out = step(*args)
            samples.append((time.perf_counter() - t0) * 1e6)
            if on_tick is not None:
                on_tick()
            return out

        experiment.controller.step = timed  # type: ignore[method-assign, assignment]
        try:
            while not experiment.done and len(samples) < min_ticks:
                experiment.step()
        finally:
            experiment.close()
        run += 1
    return samples


def _replayed_ticks(min_ticks: int, on_tick: Callable[[], None] | None) -> list[float]:
    """The same controller ticks on recorded board states, back to back (no simulator step in between)."""
    samples: list[float] = []
    for reference in ("sine", "step"):
        experiment = BoardExperiment(BoardConfig(reference=reference))
        experiment.start()
        recorded: list[tuple[object, object, float]] = []
        step = experiment.controller.step

        def record(
            obs: object, ref: object, dt: float, step: Callable[..., object] = step, into: list = recorded
        ) -> object:
            into.append((obs, copy.deepcopy(ref), dt))
            return step(obs, ref, dt)

        experiment.controller.step = record  # type: ignore[method-assign, assignment]
        wanted = min_ticks - len(samples)
        try:
            while not experiment.done and len(recorded) < wanted:
                experiment.step()
        finally:
            experiment.close()
        controller = ForceMotionController(
            ArmModel(base_xyz_m=experiment.config.base_xyz_m),
            experiment.controller.contact,
            experiment.config.controller,
        )
        for obs, ref, dt in recorded:
            t0 = time.perf_counter()
            with contextlib.suppress(QpError):
                controller.step(obs, ref, dt)  # type: ignore[arg-type]
            samples.append((time.perf_counter() - t0) * 1e6)
            if on_tick is not None:
                on_tick()
        if len(samples) >= min_ticks:
            break
    return samples


def _outer_loop_call_us(calls: int = 20_000) -> float:
    """Median µs of the compiled outer loop's call alone (``_outer_loop_compiled``) on one board state, repeated.

    Most of it is numba unboxing the call's arguments, which is what laying the references and gains out in flat
    buffers cut; the tick's figures are too noisy on a shared machine to show a 2 µs change on their own.
    """
    experiment = BoardExperiment(BoardConfig(reference="sine"))
    experiment.start()
    try:
        while experiment.time_s < 0.5:
            experiment.step()
    finally:
        experiment.close()
    controller = experiment.controller
    call, ctx = controller._outer_loop_compiled, controller._ctx  # the last tick's context: its obs, ref and dyn
    samples = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        call(ctx)
        samples[i] = (time.perf_counter() - t0) * 1e6
    return float(np.median(samples))


CHUNK_TICKS = 2_000  # the compiled and the task-by-task outer loop take turns in chunks of this many ticks


def bench_controller(min_ticks: int = 10_000, on_tick: Callable[[], None] | None = None) -> dict[str, object]:
    # Taking turns keeps a change of the machine's load from landing on one path only.
    fast_samples: list[float] = []
    task_samples: list[float] = []
    while len(fast_samples) < min_ticks:
        chunk = min(CHUNK_TICKS, min_ticks - len(fast_samples))
        fast_samples += _timed_ticks("daqp", chunk, on_tick, compiled=True)
        task_samples += _timed_ticks("daqp", chunk, on_tick, compiled=False)
    fast, by_task = np.asarray(fast_samples), np.asarray(task_samples)
    replay = np.asarray(_replayed_ticks(min_ticks, on_tick))
    paper = np.asarray(_timed_ticks("osqp", min_ticks, on_tick))
    outer_loop_call_us = _outer_loop_call_us()
    return {
        "tick_median_us": float(np.median(fast)),
        "tick_p99_us": float(np.percentile(fast, 99)),
        "ticks": int(fast.size),
        "tick_replay_median_us": float(np.median(replay)),
        "tick_replay_p99_us": float(np.percentile(replay, 99)),
        "replay_ticks": int(replay.size),
        "task_path_tick_median_us": float(np.median(by_task)),
        "task_path_ticks": int(by_task.size),
        "task_path": "ForceMotionController(compiled=False): the outer loop task by task, in the running loop",
        "compiled_outer_loop_speedup": float(np.median(by_task) / np.median(fast)),
        "outer_loop_call_median_us": outer_loop_call_us,
        "outer_loop_call": "ForceMotionController._outer_loop_compiled alone, 20,000 calls on one board state",
        "solver": "daqp",
        "paper_path_tick_median_us": float(np.median(paper)),
        "paper_path_tick_p99_us": float(np.percentile(paper, 99)),
        "paper_path_ticks": int(paper.size),
        "paper_path_solver": "qpsolvers.solve_qp(..., solver='osqp')",
        "speedup": float(np.median(paper) / np.median(fast)),
        "tick_contents": "dynamics (pinocchio) + outer loop (7) + QP build (13) + solve",
        "tick_measured_in": "the running board loop (a PyBullet step between ticks)",
        "replay_measured_in": "the same recorded states, ticked back to back",
        "board": dataclasses.asdict(BoardConfig())["reference"] + "+step",
    }


def bench_solvers(repeats: int = 2000) -> dict[str, object]:
    """Solve one board-run QP (mid-slide, sine reference) repeatedly with every solver; compare to quadprog."""
    from controller.qp.solvers import SOLVERS, make_solver

    experiment = BoardExperiment(BoardConfig(reference="sine"))
    experiment.start()
    try:
        while experiment.time_s < 1.0:
            experiment.step()
    finally:
        experiment.close()
    problem = experiment.controller.builder.problem
    reference = make_solver("quadprog").solve(problem).u
    results: dict[str, object] = {"variables": problem.nu, "inequalities": problem.n_in, "equalities": problem.n_eq}
    for name in SOLVERS:
        solver = make_solver(name)
        times, solution = [], None
        for _ in range(repeats if name != "osqp" else max(100, repeats // 10)):
            t0 = time.perf_counter()
            solution = solver.solve(problem)
            times.append((time.perf_counter() - t0) * 1e6)
        assert solution is not None
        results[name] = {
            "median_us": float(np.median(times)),
            "p99_us": float(np.percentile(times, 99)),
            "max_abs_diff_vs_quadprog": float(np.abs(solution.u - reference).max()),
            "status": solution.status.value,
        }
    return results
