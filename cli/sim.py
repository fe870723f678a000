"""``sonospine sim board``: the paper's Section IV-A simulation, with its Fig. 7-style figure and metrics.json;
``sonospine sim us-server``: simulated ultrasound served over OpenIGTLink as PLUS Server does (``cli/us_server.py``);
``sonospine sim xarm-double``: a stand-in for the xArm 6 controller box and its FT300 (``cli/xarm_double.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.progress import BarColumn, TextColumn, TimeRemainingColumn

from cli.progress import progress_bar
from controller.errors import ControllerError

app = typer.Typer(help="Simulations of the paper's experiments.", no_args_is_help=True)


def run_board(
    reference: str, friction: float, force_n: float | None, contact_model: str, out: Path, *, quiet: bool = False
) -> dict[str, object]:
    """Run one board experiment with a progress bar; write metrics.json, trace.csv and board.png into ``out``."""
    from controller.experiments.board import BoardConfig, BoardExperiment
    from controller.experiments.board_plot import plot_board

    config = BoardConfig(
        reference=reference,
        friction_mu=friction,
        force_n=force_n,
        contact_model=contact_model,  # type: ignore[arg-type]
        snapshots=True,
    )
    experiment = BoardExperiment(config)
    experiment.start()
    with progress_bar(
        TextColumn(f"board · {reference} · μ={friction:g}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(),
        disable=quiet,
    ) as progress:
        task = progress.add_task("run", total=experiment.total_ticks)
        try:
            while not experiment.done:
                experiment.step()
                progress.advance(task)
        finally:
            experiment.close()
    metrics = experiment.result()
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    _write_trace(experiment, out / "trace.csv")
    figure = plot_board(experiment, out / "board.png")
    return {"metrics": metrics, "figure": str(figure), "metrics_file": str(out / "metrics.json")}


def _write_trace(experiment: object, path: Path) -> None:
    import numpy as np

    a = experiment.trace.arrays()  # type: ignore[attr-defined]
    columns = np.column_stack(
        [
            a["time_s"],
            a["force_ref_n"],
            a["force_ft_n"],
            a["force_contact_n"],
            a["p_world_m"],
            a["p_ref_m"],
            a["orientation_error_deg"],
        ]
    )
    header = "time_s,force_ref_n,force_ft_n,force_contact_n,x_m,y_m,z_m,x_ref_m,y_ref_m,z_ref_m,orientation_error_deg"
    np.savetxt(path, columns, delimiter=",", header=header, comments="", fmt="%.9g")


@app.command("board")
def board(
    reference: str = typer.Option("sine", help="Force reference: sine (5 sin(πt/3) + 10 N) or step (15 N)."),
    friction: float = typer.Option(0.1, "--friction", help="Probe–board friction coefficient μ."),
    force: float | None = typer.Option(None, "--force", help="Override the step level / the sine's offset [N]."),
    contact_model: str = typer.Option("normal", help="Contact model of the QP: normal (n_c=1) or face (n_c=3)."),
    out: Path = typer.Option(Path("out/board"), help="Folder for metrics.json, trace.csv and board.png."),
) -> None:
    """Slide the probe up a board at 0.05 m/s for 6 s while tracking the force reference (Section IV-A)."""
    try:
        result = run_board(reference, friction, force, contact_model, out)
    except ControllerError as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    typer.echo(json.dumps(result["metrics"], indent=2))
    typer.echo(f"figure: {result['figure']}\nmetrics: {result['metrics_file']}")


@app.command("us-server")
def us_server(
    phantom: Path = typer.Option(..., "--phantom", help="Phantom spec (sonospine.phantom/1 JSON)."),
    port: int = typer.Option(18944, help="TCP port (PLUS Server's default 18944; 0: any free one, printed)."),
    host: str = typer.Option("127.0.0.1", help="Address to listen on (loopback unless you mean it)."),
    device_name: str = typer.Option("Image_Reference", help="The IMAGE messages' device name."),
    rate_hz: float = typer.Option(10.0, "--rate-hz", help="Frames per second."),
    pose: str = typer.Option("sweep", help="Probe pose: fixed (over --level) or sweep (--from → --to and back)."),
    level: str = typer.Option("T8", help="The fixed pose's level (over its spinous process)."),
    sweep_from: str = typer.Option("T12", "--from", help="The sweep's first level."),
    sweep_to: str = typer.Option("T5", "--to", help="The sweep's last level."),
    speed: float = typer.Option(10.0, help="Sweep speed on the skin [mm/s]."),
    force: float = typer.Option(9.0, help="Contact force the images are rendered at [N]."),
    duration_s: float | None = typer.Option(None, "--duration-s", help="Stop after this long (default: Ctrl-C)."),
    render_scale: float = typer.Option(
        1.0, "--render-scale", help="Form the image at 1, 0.5 or 0.25 of full resolution (the scan world uses 0.25)."
    ),
) -> None:
    """Render simulated B-mode frames and serve them over OpenIGTLink as PLUS Server does (IMAGE with its
    timestamp and image-to-reference matrix, TRANSFORM ProbeToReference). Prints one JSON line when listening and
    one with the frame count at the end."""
    from dataclasses import asdict

    from cli.us_server import StreamerConfig, announce_json, serve
    from controller.errors import InteropError
    from models.errors import ModelsError

    try:
        config = StreamerConfig(
            phantom_spec=phantom, host=host, port=port, device_name=device_name, rate_hz=rate_hz,
            pose=pose,  # type: ignore[arg-type]
            level=level, sweep_from=sweep_from, sweep_to=sweep_to, speed_mm_s=speed, force_n=force,
            duration_s=duration_s, render_scale=render_scale,
        )  # fmt: skip
        summary = serve(config, announce_json)
    except (ValueError, OSError, InteropError, ModelsError) as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    typer.echo(json.dumps(asdict(summary)))


@app.command("xarm-double")
def xarm_double(
    port: int = typer.Option(18333, help="TCP port of the SDK's calls (0: any free one, printed)."),
    host: str = typer.Option("127.0.0.1", help="Address to listen on (loopback unless you mean it)."),
    ft_pty: bool = typer.Option(False, "--ft-pty", help="Stream the FT300's frames on a pseudo-terminal (printed)."),
    phantom_dir: Path | None = typer.Option(
        None, "--phantom-dir", help="A phantom folder: the arm parked above its back (default: an empty table)."
    ),
    report_hz: float = typer.Option(10.0, "--report-hz", help="The SDK's report stream (its properties) [Hz]."),
    physics_dt_s: float = typer.Option(0.002, "--physics-dt-s", help="PyBullet step (two per 250 Hz servo cycle)."),
    feedback_latency_s: float = typer.Option(0.004, "--feedback-latency-s", help="Age of the joint states answered."),
    duration_s: float | None = typer.Option(None, "--duration-s", help="Stop after this long (default: SIGTERM)."),
) -> None:
    """Stand in for the xArm 6 controller box: the SDK's calls over TCP (``double://HOST:PORT``) move the PyBullet
    arm in real time (servo mode, the box's codes and limits); the FT300's stream on a pty. Prints one JSON line
    when listening and one with its statistics at the end."""
    from dataclasses import asdict

    from cli.xarm_double import announce_json, config_from_options, run

    try:
        config = config_from_options(host, port, ft_pty, report_hz, physics_dt_s, feedback_latency_s)
        stats = run(phantom_dir, config, announce_json, duration_s)
    except (ControllerError, OSError) as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    typer.echo(json.dumps({"stats": asdict(stats)}))
