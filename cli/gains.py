"""``sonospine gains fit|plot`` and ``sonospine bench gains``: learn impedance gains from demonstrations."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from controller.impedance.errors import ImpedanceError

bench = typer.Typer()

app = typer.Typer(help="Learn variable impedance gains from demonstrations (paper Section III).", no_args_is_help=True)


def _fail(exc: Exception) -> typer.Exit:
    typer.echo(f"error: {exc}", err=True)
    return typer.Exit(code=2)


def _summary(model: Any, out: Path) -> dict[str, Any]:
    schedule = model.schedule
    stiffness = np.linalg.eigvalsh(schedule.table[:, 0])
    rot = np.linalg.eigvalsh(schedule.table[:, 2])
    return {
        "out": str(out),
        "demonstrations": len(model.sources),
        "n_points": len(model.time_s),
        "duration_s": schedule.duration_s,
        "fit_time_s": model.fit_time_s,
        "components": {
            name: {
                "iterations": q.fit.iterations,
                "converged": q.fit.converged,
                "average_log_likelihood": float(q.fit.log_likelihood_history[-1]),
            }
            for name, q in model.quantities.items()
        },
        "K_u_P_eigen_n_per_m": [float(stiffness.min()), float(stiffness.max())],
        "K_R_P_eigen_nm_per_rad": [float(rot.min()), float(rot.max())],
        "raw_inverse_position_max": float(np.linalg.eigvalsh(model.quantities["position"].raw_inverse).max()),
        "min_damping_ratio": schedule.min_damping_ratio,
    }


@app.command("fit")
def fit(
    demos_dir: Path = typer.Argument(..., help="Folder of sonospine.demo/1 files (*.demo.json)."),
    components: int = typer.Option(4, "--components", "-k", help="GMM components K (paper: 4)."),
    out: Path = typer.Option(Path("gains.json"), "--out", help="Where to write the sonospine.gains/1 file."),
    points: int = typer.Option(200, help="N: points per aligned demonstration (paper: 200)."),
    tol: float = typer.Option(1e-4, help="EM stops when the average log-likelihood gains less than this."),
    reg_covar: float = typer.Option(1e-6, help="Relative covariance regularisation of the GMM."),
    seed: int = typer.Option(0, help="Seed of the k-means initialisation."),
    dtw: bool = typer.Option(True, "--dtw/--no-dtw", help="Align by dynamic time warping (else stretch linearly)."),
    orientation_reference: str = typer.Option("mean", help="ωθ about the demos' mean orientation or 'identity'."),
) -> None:
    """Fit GMM/GMR to the demonstrations and write the gain schedule; prints a JSON summary."""
    from controller.impedance.demonstration import load_demonstrations
    from controller.impedance.fit import FitConfig, fit_gains
    from controller.impedance.gains_file import write_gains
    from controller.impedance.gmm import GmmConfig

    if orientation_reference not in ("mean", "identity"):
        raise _fail(ValueError(f"--orientation-reference={orientation_reference!r}; allowed: mean, identity"))
    try:
        config = FitConfig(
            gmm=GmmConfig(n_components=components, tol=tol, reg_covar=reg_covar, seed=seed),
            n_points=points,
            use_dtw=dtw,
            orientation_reference="mean" if orientation_reference == "mean" else "identity",
        )
        demos = load_demonstrations(demos_dir, config.sample_rate_hz)
        model = fit_gains(demos, config)
        write_gains(model, out)
    except ImpedanceError as exc:
        raise _fail(exc) from exc
    typer.echo(json.dumps(_summary(model, out), indent=2))


@app.command("plot")
def plot(
    gains_file: Path = typer.Argument(..., help="A sonospine.gains/1 file."),
    out: Path = typer.Option(Path("gains.png"), "--out", help="Figure to write (PNG)."),
) -> None:
    """Draw the Fig. 9-style figure: demonstrations, GMM ellipses, GMR mean and band, stiffness profile."""
    from controller.impedance.figure import plot_gains
    from controller.impedance.gains_file import load_gains

    try:
        doc = load_gains(gains_file)
    except ImpedanceError as exc:
        raise _fail(exc) from exc
    typer.echo(json.dumps({"out": str(plot_gains(doc, out))}))


def _median_us(samples_s: list[float], per: int) -> float:
    return statistics.median(samples_s) / per * 1e6


@bench.command("gains")
def bench_gains(
    repeats: int = typer.Option(15, help="Fits to time (the median is reported)."),
    ticks: int = typer.Option(20000, help="Lookups per timing round."),
    seed: int = typer.Option(0, help="Seed of the simulated expert."),
) -> None:
    """Fit time for M = 5 × N = 200 and the per-tick schedule lookup time; prints JSON."""
    from controller.impedance.expert import SimulatedExpert
    from controller.impedance.fit import fit_gains

    demos = SimulatedExpert(seed=seed).demonstrations(5)
    fit_times = []
    model = None
    with typer.progressbar(range(repeats), label="fitting") as bar:
        for _ in bar:
            start = time.perf_counter()
            model = fit_gains(demos)
            fit_times.append(time.perf_counter() - start)
    assert model is not None
    schedule = model.schedule.for_speed(0.036, 0.003)  # a scan at the paper's 3 mm/s
    buffer = schedule.buffer()
    rng = np.random.default_rng(seed)
    times = [float(t) for t in rng.uniform(0.0, schedule.duration_s, ticks)]
    progress = [float(p) for p in rng.uniform(0.0, 1.0, ticks)]
    lookups: dict[str, list[float]] = {"write_into": [], "write_progress_into": [], "at": []}
    for _ in range(7):
        start = time.perf_counter()
        for t in times:
            schedule.write_into(t, buffer)
        lookups["write_into"].append(time.perf_counter() - start)
        start = time.perf_counter()
        for p in progress:
            schedule.write_progress_into(p, buffer)
        lookups["write_progress_into"].append(time.perf_counter() - start)
        start = time.perf_counter()
        for t in times[: ticks // 10]:
            schedule.at(t)
        lookups["at"].append(time.perf_counter() - start)
    result = {
        "fit_M5_N200_s": {
            "median": statistics.median(fit_times),
            "min": min(fit_times),
            "max": max(fit_times),
            "target": 0.5,
        },
        "lookup_us_per_tick": {
            "write_into (hot loop, time)": _median_us(lookups["write_into"], ticks),
            "write_progress_into (hot loop, progress)": _median_us(lookups["write_progress_into"], ticks),
            "at (allocating, not for the tick)": _median_us(lookups["at"], ticks // 10),
            "target": 5.0,
        },
        "schedule_points": len(schedule.time_s),
        "repeats": repeats,
        "ticks": ticks,
    }
    typer.echo(json.dumps(result, indent=2))
