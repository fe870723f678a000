"""``sonospine bench reconstruction``: time from the end of a full T1–L5 scan to the coronal image and the angles.

A full scan is ~500 mm of spine at 3 mm/s and 10 frames/s: ~1,700 frames of 480 × 640. The frames are rendered
first (a simulated sweep, not timed) and written as the worker writes them (a ``sonospine.frames/1`` directory,
fsynced). Then each timed run starts a **fresh Python process** (nothing warm but the OS page cache, as right
after a scan) that reads the directory, compounds the volume, projects the coronal image, measures the curves and
writes coronal.png, coronal_annotated.png and curvature.json. ``seconds`` is the median of the runs, imports
excluded (``import_s``, reported apart: a long-lived service pays them once).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import typer

from cli.progress import progress_bar

bench = typer.Typer()

_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from models.curvature.imaging import ImagingConfig, analyse_directory
from models.reconstruction.compounding import CompoundingConfig
from models.reconstruction.pipeline import ReconstructionConfig
t1 = time.perf_counter()
spacing = CompoundingConfig(spacing_mm=float(sys.argv[3]))
config = ImagingConfig(reconstruction=ReconstructionConfig(compounding=spacing))
outcome = analyse_directory(sys.argv[1], sys.argv[2], config)
t2 = time.perf_counter()
grid = outcome.reconstruction.volume.grid
print(json.dumps({"import_s": t1 - t0, "seconds": t2 - t1, "stages": outcome.seconds, "voxels": grid.voxels,
                  "shape_yxz": list(grid.shape), "frames": len(outcome.reconstruction.tracking),
                  "curves": outcome.report["curves"]}))
"""


def _make_frames(frames_dir: Path, frames: int, render_scale: float) -> None:
    from models.phantom import build_phantom, parse_spec
    from models.phantom.spec import EXAMPLE_SPEC
    from models.reconstruction.simulate import SweepConfig, iter_sweep
    from models.reconstruction.store import FramesWriter

    phantom = build_phantom(parse_spec({**EXAMPLE_SPEC, "vertebra_scale": 1.3}))  # a tall adult: T1–L5 ≈ 490 mm
    y0, y1 = phantom.y_range_mm
    step = 0.3
    start = 0.5 * (y0 + y1) - 0.5 * step * (frames - 1)
    config = SweepConfig(step_mm=step, start_mm=start, stop_mm=start + step * (frames - 1), render_scale=render_scale)
    meta = {"source": "bench reconstruction", "phantom": phantom.spec.name}
    with progress_bar() as bar, FramesWriter(frames_dir, meta=meta, background=True) as writer:
        task = bar.add_task("rendering the scan (not timed)", total=frames)
        for frame in iter_sweep(phantom, config):
            writer.append(frame)
            bar.advance(task, 1)


@bench.command("reconstruction")
def bench_reconstruction(
    frames: int = typer.Option(1700, help="Frames in the scan (1,700 ≈ 510 mm at 3 mm/s and 10 frames/s)."),
    spacing_mm: float = typer.Option(0.5, help="Voxel spacing in mm."),
    repeat: int = typer.Option(3, help="Timed runs, each in a fresh process."),
    render_scale: float = typer.Option(1.0, help="Simulator resolution for the frames (0.5 renders faster)."),
    frames_dir: Path | None = typer.Option(None, help="Reuse (or keep) the frames here instead of a temporary dir."),
) -> None:
    """Seconds from the end of a full scan to coronal.png + curvature.json on this machine (JSON)."""
    with tempfile.TemporaryDirectory(prefix="sonospine-bench-") as tmp:
        directory = frames_dir or Path(tmp) / "frames"
        if not (directory / "frames.json").exists():
            _make_frames(directory, frames, render_scale)
        runs = []
        for i in range(repeat):
            out = Path(tmp) / f"out-{i}"
            child = subprocess.run(
                [sys.executable, "-c", _CHILD, str(directory), str(out), str(spacing_mm)],
                check=True,
                capture_output=True,
                text=True,
            )
            runs.append(json.loads(child.stdout.strip().splitlines()[-1]))
    seconds = [r["seconds"] for r in runs]
    median = statistics.median(seconds)
    best = min(runs, key=lambda r: abs(r["seconds"] - median))  # the run whose stages are shown
    result = {
        "benchmark": "reconstruction",
        "frames": runs[0]["frames"],
        "frame_shape": [480, 640],
        "spacing_mm": spacing_mm,
        "voxels": runs[0]["voxels"],
        "volume_shape_yxz": runs[0]["shape_yxz"],
        "seconds": round(median, 3),
        "seconds_runs": [round(s, 3) for s in seconds],
        "import_s": round(statistics.median(r["import_s"] for r in runs), 3),
        "stages_s": {k: round(v, 3) for k, v in best["stages"].items()},
        "target_seconds": 5.0,
        "fresh_process_per_run": True,
        "cpu_count": os.cpu_count(),
        "load_average": round(os.getloadavg()[0], 2),
        "curves": best["curves"],
    }
    typer.echo(json.dumps(result, indent=2))


@bench.command("curvature")
def bench_curvature(
    step_mm: float = typer.Option(0.3, help="Frame spacing in mm (0.3 = 3 mm/s at 10 frames/s, the paper's scan)."),
    render_scale: float = typer.Option(1.0, help="Simulator resolution (1.0 = 640 × 480; 0.5 renders faster)."),
    phantoms: int = typer.Option(0, help="Only the first N phantoms of the evaluation set (0 = all)."),
    detector: bool = typer.Option(False, help="Detections from the shipped detector instead of truth + noise."),
) -> None:
    """Accuracy of SPA and Cobb estimate on the evaluation set (simulated sweeps, detections = truth + noise): JSON
    with every curve's errors and the mean/max against the targets (SPA ≤ 3° mean, ≤ 5° max; Cobb ≤ 4° mean)."""
    import time

    from models.curvature.evaluation import EVALUATION_SET, curve_errors, summarise
    from models.curvature.measure import measure_curvature
    from models.phantom import build_phantom
    from models.reconstruction.pipeline import reconstruct_frames
    from models.reconstruction.simulate import SweepConfig, simulate_sweep

    specs = EVALUATION_SET[: phantoms or None]
    detect = None
    if detector:
        from models.detector import SpinousProcessDetector

        detect = SpinousProcessDetector.load_default().detect
    errors = []
    seconds = []
    with progress_bar() as bar:
        task = bar.add_task("sweeping, reconstructing, measuring", total=len(specs))
        for spec in specs:
            phantom = build_phantom(spec)
            sweep = SweepConfig(step_mm=step_mm, render_scale=render_scale, margin_mm=10.0)
            batch = simulate_sweep(phantom, sweep, detector=detect)
            started = time.perf_counter()
            rec = reconstruct_frames(batch)
            result = measure_curvature(rec.tracking, rec.coronal)
            seconds.append(time.perf_counter() - started)
            errors += curve_errors(phantom, result)
            bar.advance(task, 1)
    summary = summarise(errors)
    out = {
        "benchmark": "curvature",
        "step_mm": step_mm,
        "render_scale": render_scale,
        "detections": "shipped detector (models/detector/weights/spinous_v1.pt)"
        if detector
        else "simulator truth + noise (lateral σ 0.8 mm, depth σ 0.5 mm, 5 % misses, 3 % false)",
        "phantoms": [s.name for s in specs],
        "summary": summary.to_json(),
        "targets": {"spa_mean_abs_deg": 3.0, "spa_max_abs_deg": 5.0, "cobb_mean_abs_deg": 4.0},
        "met": {
            "spa_mean": summary.spa_mean_abs_deg <= 3.0,
            "spa_max": summary.spa_max_abs_deg <= 5.0,
            "cobb_mean": summary.cobb_mean_abs_deg <= 4.0,
        },
        "reconstruct_and_measure_s_median": round(statistics.median(seconds), 3),
        "curves": [e.to_json() for e in errors],
    }
    typer.echo(json.dumps(out, indent=2))
