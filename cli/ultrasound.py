"""``sonospine us render|gallery`` and ``sonospine bench ultrasound``: the simulated ultrasound probe."""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from models.errors import ModelsError

bench = typer.Typer()

app = typer.Typer(help="Simulated B-mode ultrasound frames from a phantom.", no_args_is_help=True)


def _fail(exc: Exception) -> typer.Exit:
    typer.echo(f"error: {exc}", err=True)
    return typer.Exit(code=2)


def _parse_pose(phantom: Any, pose: str, force_n: float) -> np.ndarray:
    """A pose option: a JSON file with a 4×4 "T_patient_probe" [m], a level name ("T8", "L3+12" = 12 mm
    cranial of its tip), or "x_mm,y_mm[,tilt_lateral_deg,tilt_elevation_deg,yaw_deg]" on the skin."""
    from models.ultrasound import probe_pose_on_skin
    from models.ultrasound.poses import indentation_mm, probe_pose_pressed

    press_mm = indentation_mm(phantom, force_n)
    if pose.endswith(".json"):
        T = np.array(json.loads(Path(pose).read_text())["T_patient_probe"], dtype=float)
        return T
    head = pose.replace("-", "+-").split("+")[0]
    if head.upper() in [v.level for v in phantom.vertebrae]:
        dy = float(pose[len(head) :] or 0.0)
        tip = phantom.vertebra(head.upper()).sp_tip_mm
        return probe_pose_on_skin(phantom, float(tip[0]), float(tip[1]) + dy, press_mm=press_mm)
    try:
        values = [float(v) for v in pose.split(",")]
    except ValueError:
        raise ValueError(
            f"--pose={pose!r}: expected a level (e.g. T8 or L3+12), "
            "'x_mm,y_mm[,tilt_lat,tilt_elev,yaw]' or a .json file"
        ) from None
    if len(values) not in (2, 5):
        raise ValueError(f"--pose={pose!r}: give 2 or 5 comma-separated numbers")
    return probe_pose_pressed(phantom, values[0], values[1], force_n, values[2:] if len(values) == 5 else (0, 0, 0))


def _frame_json(frame: Any) -> dict[str, Any]:
    sp = frame.spinous
    return {
        "shape": list(frame.image.shape),
        "pixel_spacing_mm": list(frame.pixel_spacing_mm),
        "T_patient_probe": np.round(frame.T_patient_probe, 6).tolist(),
        "contact_force_n": frame.contact_force_n,
        "coupled_fraction": round(frame.coupled_fraction, 4),
        "force_factor": round(frame.force_factor, 4),
        "sp_in_view": frame.sp_in_view,
        "spinous": None
        if sp is None
        else {
            "level": sp.level,
            "row_px": round(sp.row_px, 2),
            "col_px": round(sp.col_px, 2),
            "lateral_mm": round(sp.lateral_mm, 3),
            "depth_mm": round(sp.depth_mm, 3),
            "half_width_mm": round(sp.half_width_mm, 3),
        },
    }


@app.command("render")
def render(
    phantom_dir: Path = typer.Option(..., "--phantom", help="Phantom folder (from `sonospine phantom make`)."),
    pose: str = typer.Option(
        ..., help="Level ('T8', 'L3+12' = 12 mm cranial), 'x_mm,y_mm[,tilt_lat,tilt_elev,yaw]', or a .json 4×4."
    ),
    out: Path = typer.Option(Path("frame.png"), help="PNG to write (640 × 480, 8-bit grey)."),
    force_n: float = typer.Option(10.0, "--force-n", help="Contact force [N] (also sets the tissue indentation)."),
    render_scale: float = typer.Option(1.0, help="1.0 full resolution, 0.5 render at half and upsample."),
    model: str = typer.Option("legacy", help="Image formation: 'legacy' (the default) or 'physics'."),
) -> None:
    """Render one frame; prints its ground truth (spinous process in pixels) as JSON."""
    from PIL import Image

    from models.phantom import load_phantom
    from models.ultrasound import UltrasoundConfig, UltrasoundSimulator

    try:
        config = UltrasoundConfig(render_scale=render_scale, model=model)  # checked before any work
        phantom = load_phantom(phantom_dir)
        T = _parse_pose(phantom, pose, force_n)
        frame = UltrasoundSimulator(phantom, config).render(T, force_n)
    except (ModelsError, ValueError, OSError, KeyError) as exc:
        raise _fail(exc) from None
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame.image).save(out)
    typer.echo(json.dumps({"out": str(out), **_frame_json(frame)}, indent=2))


@app.command("gallery")
def gallery(
    out: Path = typer.Option(Path("docs/models/gallery"), help="Folder for the frames and gallery.png."),
    detect: bool = typer.Option(True, "--detect/--no-detect", help="Overlay the shipped detector's output."),
    model: str = typer.Option("legacy", help="Image formation: 'legacy' or 'physics' (files get a 'physics_' prefix)."),
) -> None:
    """Representative frames of the example phantom: on a spinous process, between vertebrae, off-centre, low
    force, tilted off the skin; with the true tip (green cross) and the detection (red dot)."""
    from PIL import Image, ImageDraw

    from models.phantom import build_phantom, parse_spec
    from models.phantom.spec import EXAMPLE_SPEC
    from models.ultrasound import UltrasoundConfig, UltrasoundSimulator
    from models.ultrasound.poses import probe_pose_pressed

    phantom = build_phantom(parse_spec(EXAMPLE_SPEC))
    try:
        sim = UltrasoundSimulator(phantom, UltrasoundConfig(model=model))
    except ModelsError as exc:
        raise _fail(exc) from None
    prefix = "" if model == "legacy" else f"{model}_"
    detector = None
    if detect:
        from models.detector import SpinousProcessDetector

        detector = SpinousProcessDetector.load_default()
    gaps = {v.level: v.sp_tip_mm for v in phantom.vertebrae}
    l3, l4, t8 = gaps["L3"], gaps["L4"], gaps["T8"]
    mid_y = float((l3[1] + l4[1]) / 2.0)
    mid_x = float(phantom.skin.midline_mm(np.array(mid_y))[0])
    cases: list[tuple[str, str, float, float, float, float]] = [
        ("spinous_L3", "on the L3 spinous process, 10 N", float(l3[0]), float(l3[1]), 10.0, 0.0),
        ("spinous_T8", "on the T8 spinous process, 10 N", float(t8[0]), float(t8[1]), 10.0, 0.0),
        ("between_L3_L4", "between L3 and L4, 10 N", mid_x, mid_y, 10.0, 0.0),
        ("off_centre_L3", "L3, probe 15 mm to the patient's right", float(l3[0]) + 15.0, float(l3[1]), 10.0, 0.0),
        ("low_force_L3", "L3, 1.5 N (poor coupling)", float(l3[0]), float(l3[1]), 1.5, 0.0),
        ("tilted_L3", "L3, probe tilted 12° across the back", float(l3[0]), float(l3[1]), 10.0, 12.0),
    ]
    out.mkdir(parents=True, exist_ok=True)
    tiles, records = [], []
    for name, caption, x, y, force, tilt in cases:
        T = probe_pose_pressed(phantom, x, y, force, (tilt, 0.0, 0.0))
        frame = sim.render(T, force)
        Image.fromarray(frame.image).save(out / f"{prefix}{name}.png")
        tile = Image.fromarray(frame.image).convert("RGB")
        draw = ImageDraw.Draw(tile)
        draw.line([(319.5, 0), (319.5, 479)], fill=(0, 160, 0), width=1)
        record: dict[str, Any] = {"name": name, "caption": caption, **_frame_json(frame)}
        if frame.spinous is not None:
            c, r = frame.spinous.col_px, frame.spinous.row_px
            draw.line([(c - 8, r), (c + 8, r)], fill=(0, 255, 0), width=2)
            draw.line([(c, r - 8), (c, r + 8)], fill=(0, 255, 0), width=2)
        if detector is not None:
            d = detector.detect(frame.image)
            record["detection"] = {
                "present": d.present,
                "confidence": round(d.confidence, 3),
                "x_px": round(d.x_px, 2),
                "y_px": round(d.y_px, 2),
                "lateral_offset_mm": round(d.lateral_offset_mm, 3),
            }
            if d.present:
                draw.ellipse([d.x_px - 6, d.y_px - 6, d.x_px + 6, d.y_px + 6], fill=(255, 0, 0))
            caption += f" | detector: {'yes' if d.present else 'no'} ({d.confidence:.2f})"
        draw.rectangle([0, 0, 639, 18], fill=(0, 0, 0))
        draw.text((6, 3), caption, fill=(255, 255, 255))
        tiles.append(tile)
        records.append(record)
    sheet = Image.new("RGB", (640 * 3, 480 * 2))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % 3) * 640, (i // 3) * 480))
    sheet.resize((640 * 3 // 2, 480)).save(out / f"{prefix}gallery.png")
    (out / f"{prefix}gallery.json").write_text(json.dumps(records, indent=2) + "\n")
    typer.echo(json.dumps({"out": str(out), "frames": [r["name"] for r in records]}, indent=2))


@bench.command("ultrasound")
def bench_ultrasound(
    frames: int = typer.Option(150, help="Frames timed per model (a sweep up the example phantom's spine)."),
    render_scale: float = typer.Option(1.0, help="1.0 = form the image at full resolution; 0.5 = at half, upsampled."),
) -> None:
    """Render rate of both simulator models on this machine, in the same run: JSON with each model's median
    frames_per_s and the physics/legacy ratio. The two are timed frame by frame in turn, so a busy machine slows
    both alike; the medians are what to quote."""
    from models.phantom import build_phantom, parse_spec
    from models.phantom.spec import EXAMPLE_SPEC
    from models.ultrasound import UltrasoundConfig, UltrasoundSimulator, probe_pose_on_skin

    phantom = build_phantom(parse_spec(EXAMPLE_SPEC))
    sims, setup_s = {}, {}
    for model in ("legacy", "physics"):
        started = time.perf_counter()
        config = UltrasoundConfig(render_scale=render_scale, model=model)
        sims[model] = UltrasoundSimulator(phantom, config)
        setup_s[model] = round(time.perf_counter() - started, 2)
    y0, y1 = phantom.y_range_mm
    ys = np.linspace(y0, y1, frames)
    poses = [
        probe_pose_on_skin(phantom, float(phantom.skin.midline_mm(np.array(y))[0]), float(y), press_mm=2.0) for y in ys
    ]
    for T in poses[:10]:  # warm-up (numba compiles the physics kernels on the very first call)
        for sim in sims.values():
            sim.render(T, 10.0)
    times: dict[str, list[float]] = {m: [] for m in sims}
    cpu: dict[str, float] = dict.fromkeys(sims, 0.0)
    for T in poses:
        for model, sim in sims.items():
            c, t = time.process_time(), time.perf_counter()
            sim.render(T, 10.0)
            times[model].append((time.perf_counter() - t) * 1e3)
            cpu[model] += time.process_time() - c
    results = {}
    for model, ts in times.items():
        ts.sort()
        median = statistics.median(ts)
        results[model] = {
            "frames_per_s": round(1000.0 / median, 1),
            "frames_per_cpu_s": round(len(ts) / max(cpu[model], 1e-9), 1),  # one uncontended core; see load_average
            "median_ms": round(median, 3),
            "p99_ms": round(ts[int(0.99 * (len(ts) - 1))], 3),
            "setup_s": setup_s[model],
        }
    legacy_cfg = sims["legacy"].config
    out = {
        "benchmark": "ultrasound",
        "frames_per_s": results["legacy"]["frames_per_s"],  # the default model's rate (as before)
        "models": results,
        "physics_over_legacy_rate": round(results["physics"]["frames_per_s"] / results["legacy"]["frames_per_s"], 3),
        "frames": frames,
        "output_resolution": [640, 480],
        "formed_resolution": [round(640 * render_scale), round(480 * render_scale)],
        "physics_grid": {
            "lines": round(320 * render_scale),
            "samples": round(480 * render_scale),
            "line_pitch_mm": 0.25 / render_scale,
            "sample_mm": 0.125 / render_scale,
        },
        "render_scale": render_scale,
        "upsampled": {"legacy": render_scale != 1.0, "physics": True},
        "settings": {k: getattr(legacy_cfg, k) for k in ("frequency_mhz", "dynamic_range_db", "tgc_fraction")},
        "target_frames_per_s": 30,
        "threads": 1,
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg()[0],
    }
    typer.echo(json.dumps(out, indent=2))
