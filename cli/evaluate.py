"""``sonospine eval``: evaluations against ground truth (the only command-line readers of a phantom's truth)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="Evaluations against ground truth.", no_args_is_help=True)


@app.command("scans")
def eval_scans(
    out: Path = typer.Option(Path("out/eval-scans"), help="Folder for each phantom's scan and evaluation.json."),
    speed: float = typer.Option(3.0, "--speed", help="Sweep speed [mm/s]."),
) -> None:
    """Full scans of the held-out phantom set; measured SPA/Cobb against truth, force and tracking, as JSON."""
    from controller.evaluation.scans import evaluate_set

    document = evaluate_set(out, speed_mm_s=speed, on_phantom=lambda name: typer.echo(f"scanning {name} ...", err=True))
    typer.echo(json.dumps(document["summary"], indent=2))
    typer.echo(f"details: {out / 'evaluation.json'}", err=True)


@app.command("population")
def eval_population(
    count: int = typer.Option(..., "--count", help="Phantoms to draw from the documented population (1–100,000)."),
    seed: str = typer.Option(..., "--seed", help="Population seed (an integer >= 0); phantom i is the same for any N."),
    out: Path = typer.Option(..., "--out", help="Folder for each phantom's result, the summary, table and plots."),
    address: str | None = typer.Option(None, "--address", help="A running Ray cluster (HOST:PORT); default: local."),
    workers: int | None = typer.Option(None, "--workers", help="Local Ray only: parallel scans (default: cores)."),
    speed: float = typer.Option(3.0, "--speed", help="Sweep speed [mm/s]."),
    keep_frames: bool = typer.Option(False, "--keep-frames", help="Keep every scan's frames (0.3–0.5 GB each)."),
    nice: int = typer.Option(0, "--nice", min=0, max=19, help="Scan tasks run at this lower priority (Ray's own not)."),
) -> None:
    """Closed-loop scans of N simulated patients on Ray, scored against truth: bias, MAD, Bland–Altman limits,
    ICC(2,1), the share within 5°, missed and extra curves, overall and by curve type and severity (JSON)."""
    from cli.progress import progress_bar
    from controller.evaluation.errors import EvaluationError
    from controller.evaluation.phantom_scan import ScanSettings
    from controller.evaluation.runner import PopulationRequest, run_population

    try:
        seed_value = int(seed)
    except ValueError:
        typer.echo(f"error: seed={seed!r} is not allowed; the seed must be an integer >= 0", err=True)
        raise typer.Exit(2) from None
    try:
        request = PopulationRequest(
            count, seed_value, out, address=address, workers=workers, scan=ScanSettings(speed, keep_frames, nice)
        )
        with progress_bar() as bar:
            task = bar.add_task("population scans", total=count)

            def advance(done: int, total: int, result: dict | None) -> None:
                label = "population scans" if result is None else f"{result['phantom']}: {result['state']}"
                bar.update(task, completed=done, total=total, description=label)

            report = run_population(request, on_progress=advance)
    except EvaluationError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    typer.echo(json.dumps(report.to_json(), indent=2))
    typer.echo(
        f"table: {out / 'table.md'}; plots: {out / 'bland_altman.png'}, {out / 'measured_vs_true.png'}", err=True
    )


@app.command("calibrate")
def eval_calibrate(
    out: Path = typer.Option(..., "--out", help="Calibration file to write (sonospine.cobb-calibration/1)."),
    from_runs: list[Path] = typer.Option([], "--from", help="Population run folders to fit on (closed-loop scans)."),
    count: int = typer.Option(0, "--count", help="Or: this many phantoms measured on simulated sweeps (open loop)."),
    seed: int = typer.Option(1, "--seed", help="Population seed of the open-loop phantoms (use another for eval)."),
) -> None:
    """Fit the Cobb-equivalent calibration (models.curvature.cobb_equivalent): OLS of the true Cobb angle on the
    measured Cobb estimate and SPA, with prediction intervals; on population runs or on open-loop sweeps."""
    from cli.progress import progress_bar
    from controller.evaluation.calibration import fit_calibration, open_loop_result
    from controller.evaluation.errors import EvaluationError
    from controller.evaluation.population import sample_population

    results: list[dict] = []
    for run in from_runs:
        results += [json.loads(p.read_text()) for p in sorted((run / "phantoms").glob("*/result.json"))]
    provenance: dict = {"from": [str(r) for r in from_runs]}
    if count:
        members = sample_population(count, seed)
        kept = out.with_suffix(".open-loop")  # one result a phantom, so that a rerun resumes
        kept.mkdir(parents=True, exist_ok=True)
        with progress_bar() as bar:
            task = bar.add_task("open-loop sweeps", total=count)
            for member in members:
                path = kept / f"{member.name}.json"
                if path.is_file() and json.loads(path.read_text()).get("spec") == member.spec:
                    results.append(json.loads(path.read_text()))
                else:
                    result = {**open_loop_result(member), "spec": member.spec}
                    path.write_text(json.dumps(result, indent=2) + "\n")
                    results.append(result)
                bar.advance(task, 1)
        provenance["open_loop"] = {"count": count, "seed": seed, "step_mm": 0.6, "render_scale": 0.5}
    provenance["command"] = "sonospine eval calibrate " + " ".join(
        [f"--from {r}" for r in from_runs] + ([f"--count {count} --seed {seed}"] if count else []) + [f"--out {out}"]
    )
    try:
        calibration = fit_calibration([r for r in results if r.get("state") == "done"], provenance)
    except EvaluationError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    out.write_text(json.dumps(calibration.to_json(), indent=2) + "\n")
    typer.echo(json.dumps(calibration.to_json()["with_tilts"] | {"provenance": calibration.provenance}, indent=2))


@app.command("summarise")
def eval_summarise(
    run: Path = typer.Argument(..., help="A population run folder (its phantoms/*/result.json so far)."),
) -> None:
    """The statistics, table and plots of the phantoms a population run has finished so far (it may still run)."""
    from controller.evaluation.summary import summarise_results, write_report

    results = [json.loads(p.read_text()) for p in sorted((run / "phantoms").glob("*/result.json"))]
    if not results:
        typer.echo(f"error: {run} has no finished phantom yet (phantoms/*/result.json)", err=True)
        raise typer.Exit(2)
    results.sort(key=lambda r: r["index"])
    report = summarise_results(results)
    write_report(run, report, results)
    typer.echo(json.dumps(report.to_json(), indent=2))
    typer.echo(f"table: {run / 'table.md'}", err=True)


@app.command("rescore")
def eval_rescore(
    run: Path = typer.Argument(..., help="A population run folder (only read)."),
    out: Path = typer.Option(..., "--out", help="Folder for the rescored results, summary, table and plots."),
) -> None:
    """Score a population run's finished scans again with today's scoring, without scanning (the reports, tips and
    specs kept beside each result are all it reads); the table and plots of the rescored results go to OUT."""
    from controller.evaluation.rescore import rescore_run
    from controller.evaluation.summary import summarise_results, write_report

    if run.resolve() == out.resolve():
        typer.echo(f"error: --out {out} is the run itself; the rescore writes beside it, never over it", err=True)
        raise typer.Exit(2)
    results = rescore_run(run, out)
    if not results:
        typer.echo(f"error: {run} has no finished phantom yet (phantoms/*/result.json)", err=True)
        raise typer.Exit(2)
    report = summarise_results(results)
    write_report(out, report, results)
    typer.echo(json.dumps(report.to_json(), indent=2))
    typer.echo(f"table: {out / 'table.md'}", err=True)
