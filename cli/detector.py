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


def _frames(split: str, seed: int, phantoms: int, per: int, scan_like: bool, label: str) -> Any:
    from models.detector.data import make_frames

    with progress_bar() as bar:
        task = bar.add_task(label, total=phantoms * per)
        return make_frames(split, seed, phantoms, per, scan_like=scan_like, progress=lambda k: bar.advance(task, k))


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
) -> None:
    """Train the detector from scratch on simulated phantoms; prints a JSON summary."""
    import torch

    from models.detector.train import TrainConfig
    from models.detector.train import train as run_training
    from models.detector.weights import save_weights

    torch.set_num_threads(threads)
    started = time.perf_counter()
    train_frames = _frames("train", seed, phantoms, frames_per_phantom, False, "rendering training frames")
    val_frames = _frames("val", seed, val_phantoms, 40, True, "rendering validation frames")
    render_s = time.perf_counter() - started
    config = TrainConfig(seed=seed, epochs=epochs, batch_size=batch_size, lr=lr, threads=threads)
    steps = epochs * (len(train_frames) // batch_size) * batch_size
    with progress_bar() as bar:
        task = bar.add_task("training", total=steps)
        result = run_training(config, train_frames, val_frames, progress=lambda k, _loss: bar.advance(task, k))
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
        "command": (
            f"sonospine detector train --seed {seed} --phantoms {phantoms} --frames-per-phantom {frames_per_phantom} "
            f"--val-phantoms {val_phantoms} --epochs {epochs} --batch-size {batch_size} --lr {lr} --threads {threads}"
        ),
    }
    save_weights(out, result.net, result.threshold, summary)
    typer.echo(json.dumps(summary, indent=2))


@app.command("eval")
def evaluate(
    weights: Path = typer.Option(
        None, help="Weights file (default: the shipped models/detector/weights/spinous_v1.pt)."
    ),
    phantoms: int = typer.Option(20, help="Held-out phantoms (the 'eval' seed stream, never used in training)."),
    frames_per_phantom: int = typer.Option(40, help="Frames per phantom."),
    seed: int = typer.Option(0, help="Seed of the held-out phantoms and poses."),
    poses: str = typer.Option(
        "scan", help="'scan': closed-loop scanning conditions; 'wide': the training pose spread."
    ),
    threads: int = typer.Option(2, help="Torch threads."),
) -> None:
    """Evaluate on held-out phantoms; prints the metrics as JSON."""
    from models.detector import SpinousProcessDetector
    from models.detector.evaluate import evaluate as run_eval

    if poses not in ("scan", "wide"):
        typer.echo(f"error: --poses={poses!r}; allowed: scan, wide", err=True)
        raise typer.Exit(2)
    try:
        detector = (
            SpinousProcessDetector.load(weights, threads) if weights else SpinousProcessDetector.load_default(threads)
        )
    except ModelsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    frames = _frames("eval", seed, phantoms, frames_per_phantom, poses == "scan", "rendering held-out frames")
    result: dict[str, object] = dict(run_eval(detector, frames).to_json())
    result.update({"poses": poses, "phantoms": phantoms, "seed": seed, "threshold": detector.threshold})
    typer.echo(json.dumps(result, indent=2))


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
