"""``sonospine bench controller`` and ``sonospine bench qp``: control-tick and solver costs, as JSON."""

from __future__ import annotations

import json

import typer
from rich.progress import BarColumn, TextColumn

from cli.progress import progress_bar

bench = typer.Typer()


@bench.command("controller")
def bench_controller_command(
    ticks: int = typer.Option(10_000, min=1000, help="Minimum number of timed ticks per solver path."),
) -> None:
    """Median/p99 µs of one controller tick on the board run, and the paper's qpsolvers+OSQP path for comparison."""
    from controller.experiments.bench import bench_controller

    with progress_bar(
        TextColumn("bench controller"), BarColumn(), TextColumn("{task.completed}/{task.total} ticks")
    ) as bar:
        task = bar.add_task("ticks", total=4 * ticks)
        result = bench_controller(ticks, on_tick=lambda: bar.advance(task))
    typer.echo(json.dumps(result, indent=2))


@bench.command("qp")
def bench_qp_command(repeats: int = typer.Option(2000, min=100, help="Solves per solver.")) -> None:
    """Solve the same board QP with every registered solver: median µs and agreement with quadprog."""
    from controller.experiments.bench import bench_solvers

    typer.echo(json.dumps(bench_solvers(repeats), indent=2))
