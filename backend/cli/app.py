"""``sonospine``: the single entry point. Each command group lives in its own module and is added here."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="sonospine",
    help="SonoSpine: robotic ultrasound scoliosis assessment (simulation, control, imaging, console).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks; each prints JSON with medians (this machine is noisy).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def _register() -> None:
    # Command groups register themselves on `app` / `bench_app` when imported.
    from backend.cli import (
        accounts,  # noqa: F401
        bench_api,  # noqa: F401
        bench_controller,  # noqa: F401
        bench_reconstruction,  # noqa: F401
        database,  # noqa: F401
        demo,  # noqa: F401
        demos,  # noqa: F401
        detector,  # noqa: F401
        faults,  # noqa: F401
        gains,  # noqa: F401
        phantom,  # noqa: F401
        reconstruct,  # noqa: F401
        safety,  # noqa: F401
        scan,  # noqa: F401
        serve,  # noqa: F401
        sim,  # noqa: F401
        ultrasound,  # noqa: F401
    )


_register()


def main() -> None:
    app()
