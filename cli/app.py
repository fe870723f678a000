"""``sonospine``: the single entry point, above every layer. Each module defines its own commands (an ``app`` for
a command group or top-level commands, a ``bench`` for its benchmarks); this module only composes them."""

from __future__ import annotations

import typer

from cli import (
    accounts,
    bench_api,
    bench_auth,
    bench_controller,
    bench_igtl,
    bench_loop,
    bench_reconstruction,
    bench_soak,
    bench_xarm_double,
    calibrate,
    database,
    demo,
    demos,
    detector,
    evaluate,
    faults,
    gains,
    phantom,
    reconstruct,
    robots,
    safety,
    scan,
    serve,
    sim,
    ultrasound,
)

app = typer.Typer(
    name="sonospine",
    help="SonoSpine: robotic ultrasound scoliosis assessment (simulation, control, imaging, console).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
evaluate.app.add_typer(calibrate.evaluate)  # `sonospine eval calibration` lives with the calibration commands
for commands in (serve.app, demo.app, scan.app, reconstruct.app):  # top-level commands
    app.add_typer(commands)
for name, group in {
    "sim": sim.app,
    "phantom": phantom.app,
    "us": ultrasound.app,
    "detector": detector.app,
    "demos": demos.app,
    "gains": gains.app,
    "eval": evaluate.app,
    "calibrate": calibrate.app,
    "db": database.app,
    "users": accounts.app,
    "robots": robots.app,
}.items():
    app.add_typer(group, name=name)

bench_app = typer.Typer(help="Benchmarks; each prints JSON with medians (this machine is noisy).", no_args_is_help=True)
for benchmarks in (
    bench_controller.bench,
    bench_loop.bench,
    safety.bench,
    faults.bench,
    gains.bench,
    ultrasound.bench,
    bench_igtl.bench,
    detector.bench,
    bench_reconstruction.bench,
    bench_xarm_double.bench,
    scan.bench,
    bench_api.bench,
    bench_auth.bench,
    bench_soak.bench,
):
    bench_app.add_typer(benchmarks)
app.add_typer(bench_app, name="bench")


def main() -> None:
    app()
