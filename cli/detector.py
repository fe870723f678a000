"""``sonospine detector train|eval`` and ``sonospine bench detector``: the spinous-process detector."""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from cli.progress import progress_bar
from models.errors import ModelsError

bench = typer.Typer()

app = typer.Typer(help="Spinous-process detector: train on simulated frames, evaluate.", no_args_is_help=True)


def _frames(
    split: str,
    seed: int,
    phantoms: int,
    per: int,
    scan_like: bool,
    label: str,
    recipe: Any = None,
    condition: str = "normal",
) -> Any:
    from models.detector.data import make_frames

    with progress_bar() as bar:
        task = bar.add_task(label, total=phantoms * per)
        return make_frames(
            split,
            seed,
            phantoms,
            per,
            scan_like=scan_like,
            recipe=recipe,
            condition=condition,
            progress=lambda k: bar.advance(task, k),
        )


def _recipe(world: str, randomise: bool, physics_share: float) -> Any:
    from models.detector.randomise import WorldRecipe

    try:
        return WorldRecipe(world=world, randomise=randomise, physics_share=physics_share)
    except ModelsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None


@app.command("train")
def train(
    out: Path = typer.Option(Path("out/detector/spinous_v1.pt"), help="Where to write the weights."),
    seed: int = typer.Option(0, help="Seed of the phantoms, poses, initialisation and batches."),
    phantoms: int = typer.Option(200, help="Training phantoms (drawn at random)."),
    frames_per_phantom: int = typer.Option(50, help="Frames rendered per training phantom."),
    val_phantoms: int = typer.Option(12, help="Validation phantoms (own seed stream; picks the threshold)."),
    epochs: int = typer.Option(8, help="Passes over the training frames."),
    batch_size: int = typer.Option(32, help="Batch size."),
    lr: float = typer.Option(3e-3, help="Peak learning rate (one-cycle)."),
    threads: int = typer.Option(2, help="Torch threads while training (this machine has 2 cores)."),
    world: str = typer.Option("legacy", help="Image-formation model of the frames: legacy or physics."),
    randomise: bool = typer.Option(
        False, help="Domain randomisation: model, scanner settings per phantom, noise and blur per frame."
    ),
    physics_share: float = typer.Option(0.8, help="With --randomise: share of phantoms imaged by physics."),
    init: Path = typer.Option(None, help="Start from these weights (fine-tune) instead of a fresh network."),
) -> None:
    """Train the detector on simulated phantoms (from scratch, or from --init); prints a JSON summary."""
    import torch

    from models.detector.train import TrainConfig
    from models.detector.train import train as run_training
    from models.detector.weights import load_weights, save_weights

    recipe = _recipe(world, randomise, physics_share)
    try:
        init_net = load_weights(init).net if init else None
    except ModelsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    torch.set_num_threads(threads)
    started = time.perf_counter()
    train_frames = _frames("train", seed, phantoms, frames_per_phantom, False, "rendering training frames", recipe)
    val_frames = _frames("val", seed, val_phantoms, 40, True, "rendering validation frames", recipe)
    render_s = time.perf_counter() - started
    config = TrainConfig(seed=seed, epochs=epochs, batch_size=batch_size, lr=lr, threads=threads)
    steps = epochs * (len(train_frames) // batch_size) * batch_size
    with progress_bar() as bar:
        task = bar.add_task("training", total=steps)
        result = run_training(
            config, train_frames, val_frames, progress=lambda k, _loss: bar.advance(task, k), init=init_net
        )
    recipe_flags = f" --world {world}" + (f" --randomise --physics-share {physics_share}" if randomise else "")
    init_flag = f" --init {init}" if init else ""
    summary: dict[str, Any] = {
        "weights": str(out),
        "seed": seed,
        "input": "640x480 frame averaged over 4x4 blocks -> 160x120 (0.5 mm pixels); heatmap 40x30 (2 mm cells)",
        "train_frames": len(train_frames),
        "train_visible_fraction": round(float(train_frames.visible.mean()), 4),
        "train_phantoms": phantoms,
        "val_frames": len(val_frames),
        "epochs": epochs,
        "first_batch_loss": round(result.first_batch_loss, 4),
        "epoch_losses": [round(v, 4) for v in result.epoch_losses],
        "threshold": result.threshold,
        "render_s": round(render_s, 1),
        "train_s": round(result.seconds, 1),
        "threads": threads,
        "val": result.val.to_json() if result.val else None,
        "world": world,
        "randomise": randomise,
        "physics_share": physics_share if randomise else None,
        "init": str(init) if init else None,
        "command": (
            f"sonospine detector train --seed {seed} --phantoms {phantoms} --frames-per-phantom {frames_per_phantom} "
            f"--val-phantoms {val_phantoms} --epochs {epochs} --batch-size {batch_size} --lr {lr} --threads {threads}"
            f"{recipe_flags}{init_flag}"
        ),
    }
    save_weights(out, result.net, result.threshold, summary)
    typer.echo(json.dumps(summary, indent=2))


@app.command("eval")
def evaluate(
    weights: list[Path] = typer.Option(
        None,
        help="Weights file (default: the shipped models/detector/weights/spinous_v1.pt); repeat to compare "
        "several on the same frames.",
    ),
    phantoms: int = typer.Option(20, help="Held-out phantoms (the 'eval' seed stream, never used in training)."),
    frames_per_phantom: int = typer.Option(40, help="Frames per phantom."),
    seed: int = typer.Option(0, help="Seed of the held-out phantoms and poses."),
    poses: str = typer.Option(
        "scan", help="'scan': closed-loop scanning conditions; 'wide': the training pose spread."
    ),
    threads: int = typer.Option(2, help="Torch threads."),
    world: str = typer.Option("legacy", help="Image-formation model of the held-out frames: legacy or physics."),
    condition: str = typer.Option(
        "normal", help="'normal', or 'degraded': tissue 35-45 mm, force 0.5-3 N, low gain, strong attenuation."
    ),
) -> None:
    """Evaluate on held-out phantoms; prints the metrics as JSON (one object per weights file if several)."""
    from models.detector import SpinousProcessDetector
    from models.detector.data import CONDITIONS
    from models.detector.evaluate import evaluate as run_eval

    if poses not in ("scan", "wide"):
        typer.echo(f"error: --poses={poses!r}; allowed: scan, wide", err=True)
        raise typer.Exit(2)
    if condition not in CONDITIONS:
        typer.echo(f"error: --condition={condition!r}; allowed: {', '.join(CONDITIONS)}", err=True)
        raise typer.Exit(2)
    recipe = _recipe(world, False, 0.8)
    try:
        detectors = (
            [SpinousProcessDetector.load(w, threads) for w in weights]
            if weights
            else [SpinousProcessDetector.load_default(threads)]
        )
    except ModelsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    frames = _frames(
        "eval", seed, phantoms, frames_per_phantom, poses == "scan", "rendering held-out frames", recipe, condition
    )
    setting = {"poses": poses, "world": world, "condition": condition, "phantoms": phantoms, "seed": seed}
    results: list[dict[str, object]] = []
    for i, detector in enumerate(detectors):
        result: dict[str, object] = dict(run_eval(detector, frames).to_json())
        result.update({**setting, "threshold": detector.threshold})
        if weights:
            result["weights"] = str(weights[i])
        results.append(result)
    typer.echo(json.dumps(results[0] if len(results) == 1 else results, indent=2))


@bench.command("detector")
def bench_detector(
    repeats: int = typer.Option(200, help="Timed single-frame inferences per thread setting."),
    weights: Path = typer.Option(None, help="Weights file (default: the shipped one)."),
) -> None:
    """Inference latency, batch 1, with 1 and 2 torch threads: JSON with median_ms and p99_ms."""
    import torch

    from models.detector import SpinousProcessDetector

    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, size=(480, 640), dtype=np.uint8)
    runs = []
    for threads in (1, 2):
        detector = (
            SpinousProcessDetector.load(weights, threads) if weights else SpinousProcessDetector.load_default(threads)
        )
        for _ in range(20):
            detector.detect(frame)
        times = []
        cpu_started = time.process_time()
        for _ in range(repeats):
            t = time.perf_counter()
            detector.detect(frame)
            times.append((time.perf_counter() - t) * 1e3)
        cpu_ms = (time.process_time() - cpu_started) * 1e3 / repeats
        times.sort()
        runs.append(
            {
                "threads": threads,
                "median_ms": round(statistics.median(times), 3),
                "p99_ms": round(times[int(0.99 * (len(times) - 1))], 3),
                "cpu_ms_per_frame": round(cpu_ms, 3),
                "repeats": repeats,
            }
        )
    out = {
        "benchmark": "detector",
        "input": "uint8 frame 480x640 -> network input 1x1x120x160 (4x4 block mean), batch 1",
        "target_ms": 15.0,
        "torch": torch.__version__,
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg()[0],
        "median_ms": runs[0]["median_ms"],
        "p99_ms": runs[0]["p99_ms"],
        "threads": 1,
        "runs": runs,
    }
    typer.echo(json.dumps(out, indent=2))
