"""``sonospine reconstruct FRAMES_DIR --out DIR``: volume → coronal image → curvature, from a frames directory.

With ``--simulate SPEC.json`` the frames are first made by a simulated sweep over that phantom (the probe follows
the true spinous process, as the robot's lateral guidance does), so the command runs without a robot.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from cli.progress import progress_bar
from models.errors import ModelsError

app = typer.Typer()


def simulate_frames(spec_path: Path, frames_dir: Path, step_mm: float, render_scale: float, force_n: float) -> int:
    """Render a simulated sweep of the phantom in ``spec_path`` into a new frames directory; returns the frames."""
    from models.phantom import build_phantom, load_spec
    from models.reconstruction.simulate import SweepConfig, iter_sweep, sweep_positions_mm
    from models.reconstruction.store import FramesWriter

    phantom = build_phantom(load_spec(spec_path))
    config = SweepConfig(step_mm=step_mm, render_scale=render_scale, force_n=force_n)
    total = len(sweep_positions_mm(phantom, config))
    meta = {"source": "simulated sweep", "phantom": phantom.spec.name, "step_mm": step_mm}
    with progress_bar() as bar, FramesWriter(frames_dir, meta=meta, background=True) as writer:
        task = bar.add_task("simulating the sweep", total=total)
        for frame in iter_sweep(phantom, config):
            writer.append(frame)
            bar.advance(task, 1)
    return total


@app.command("reconstruct")
def reconstruct(
    frames_dir: Path = typer.Argument(..., help="Frames directory (sonospine.frames/1), as the scan worker writes it."),
    out: Path = typer.Option(..., "--out", help="Folder for coronal.png, coronal_annotated.png, curvature.json."),
    spacing_mm: float = typer.Option(0.5, help="Voxel spacing in mm."),
    projection: str = typer.Option("max", help="Projection inside the depth band: max or mean."),
    view: str = typer.Option("posterior", help="posterior (as seen from behind: right on the right) or anterior."),
    save_volume: bool = typer.Option(False, help="Also write volume.npz (uint8, axes y, x, z)."),
    simulate: Path | None = typer.Option(
        None, help="Phantom spec (JSON): first make FRAMES_DIR by a simulated sweep over it."
    ),
    step_mm: float = typer.Option(0.3, help="With --simulate: frame spacing in mm (3 mm/s at 10 frames/s)."),
    render_scale: float = typer.Option(1.0, help="With --simulate: 1.0, 0.5 or 0.25 (see the simulator)."),
) -> None:
    """Compound the tracked frames, project the coronal image and measure the curves; prints the report fields."""
    from models.curvature.imaging import ImagingConfig, analyse_directory
    from models.reconstruction.compounding import CompoundingConfig
    from models.reconstruction.coronal import CoronalConfig
    from models.reconstruction.pipeline import ReconstructionConfig
    from models.reconstruction.render import RenderConfig
    from models.reconstruction.store import FramesReader

    try:
        if simulate is not None:
            simulate_frames(simulate, frames_dir, step_mm, render_scale, 10.0)
        config = ImagingConfig(
            reconstruction=ReconstructionConfig(
                compounding=CompoundingConfig(spacing_mm=spacing_mm),
                coronal=CoronalConfig(projection=projection),  # type: ignore[arg-type]
            ),
            render=RenderConfig(view=view),  # type: ignore[arg-type]
            save_volume=save_volume,
        )
        total = sum(len(c) for c in FramesReader(frames_dir).chunks(images=False))
        with progress_bar() as bar:
            task = bar.add_task("compounding", total=total)
            outcome = analyse_directory(frames_dir, out, config, progress=lambda k: bar.advance(task, k))
    except (ModelsError, OSError, ValueError) as exc:  # ValueError: a bad option value (config checks)
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    typer.echo(
        json.dumps(
            {
                "out": str(out),
                "files": sorted(p.name for p in outcome.files.values()),
                "frames": len(outcome.reconstruction.tracking),
                **outcome.report,
            },
            indent=2,
        )
    )
