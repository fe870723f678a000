"""The end-of-scan imaging job: frames → volume → coronal image → curvature → files and report fields.

``analyse_directory(frames_dir, out_dir)`` is what the backend runs when a scan ends (and what
``sonospine reconstruct`` runs). It writes into ``out_dir``:

- ``coronal.png`` — the coronal image with orientation marks and scale bar (:mod:`models.reconstruction.render`),
- ``coronal_annotated.png`` — the same with the spinous-process line, the end vertebrae and the angles,
- ``curvature.json`` — everything measured (schema ``sonospine.curvature/1``),
- ``volume.npz`` — only if asked (``save_volume``; it is ~10–50 MB and not needed for the report).

and returns the imaging fields of ``report.json`` (:func:`models.curvature.report.imaging_report`) with timings.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models.curvature.coverage import coverage_map
from models.curvature.measure import CurvatureConfig, CurvatureResult, measure_curvature
from models.curvature.report import imaging_report
from models.reconstruction.pipeline import Reconstruction, ReconstructionConfig, reconstruct_directory
from models.reconstruction.render import EndplateMark, Overlay, RenderConfig, RenderedImage, render_coronal

CORONAL_PNG = "coronal.png"
ANNOTATED_PNG = "coronal_annotated.png"
CURVATURE_JSON = "curvature.json"
VOLUME_NPZ = "volume.npz"


@dataclass(frozen=True)
class ImagingConfig:
    reconstruction: ReconstructionConfig = field(default_factory=ReconstructionConfig)
    curvature: CurvatureConfig = field(default_factory=CurvatureConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    annotated: bool = True
    save_volume: bool = False


@dataclass(frozen=True)
class ImagingOutcome:
    reconstruction: Reconstruction
    curvature: CurvatureResult
    picture: RenderedImage
    report: dict[str, Any]  # the imaging fields of report.json
    files: dict[str, Path]
    seconds: dict[str, float]


def _vertebra_y_mm(curvature: CurvatureResult) -> np.ndarray:
    """Where each tip's own vertebra is along the spine: the arch it was matched with, else the tip moved by the
    arch–tip offset of the matched ones around it (a thoracic tip lies up to two levels below its vertebra, so a
    name beside the tip would sit beside the wrong body); the tips themselves when none was matched."""
    tip_y = curvature.tips.xy_mm[:, 1].astype(float)
    matched = {v.tip: v.y_mm for v in curvature.vertebrae if v.source == "arch" and v.tip >= 0}
    if not matched:
        return tip_y
    k = np.array(sorted(matched))
    offset = np.array([matched[i] for i in k]) - tip_y[k]
    return tip_y + np.interp(np.arange(len(tip_y)), k, offset)


def overlay_for(curvature: CurvatureResult) -> Overlay:
    """Spinous line and tips with their level names, the endplate lines of every curve's end vertebrae, its angles."""
    line = curvature.line
    keep = line.support > 0.05
    marks, labels, legend = [], [], []
    by_y = {round(v.y_mm, 3): v for v in curvature.vertebrae}
    for number, c in enumerate(curvature.curves, start=1):
        for y in (c.upper_mm, c.lower_mm):
            v = by_y.get(round(y, 3))
            if v is not None:
                marks.append(EndplateMark(v.x_mm, v.y_mm, v.tilt_deg))
        y_mid = 0.5 * (c.upper_mm + c.lower_mm)
        side = 1.0 if c.convex == "right" else -1.0
        labels.append((float(line.x_at(y_mid)) + side * 22.0, y_mid, str(number)))
        cobb = "n/a" if c.cobb_deg is None else f"{abs(c.cobb_deg):.1f} deg"
        where = f"{c.upper_level}-{c.lower_level}" if c.levels else f"y {c.upper_mm:.0f} to {c.lower_mm:.0f} mm"
        legend.append(f"{number}: {where}, convex {c.convex}: Cobb {cobb}, SPA {abs(c.spa_deg):.1f} deg")
    # each named level at its own vertebra, on the side away from the curves' numbers (left of the line)
    for y, name in zip(_vertebra_y_mm(curvature), curvature.tip_levels, strict=False):
        if name is not None:
            labels.append((float(line.x_at(y)) - 34.0, float(y), name))
    return Overlay(
        spinous_xy_mm=np.column_stack([line.x_mm[keep], line.y_mm[keep]]),
        tips_xy_mm=curvature.tips.xy_mm,
        endplates=marks,
        labels=labels,
        legend=legend,
    )


def analyse_reconstruction(rec: Reconstruction, out_dir: Path, config: ImagingConfig | None = None) -> ImagingOutcome:
    """Measure, draw and write the files for a finished reconstruction."""
    cfg = config or ImagingConfig()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    seconds = dict(rec.seconds)
    t = time.perf_counter()
    curvature = measure_curvature(rec.tracking, rec.coronal, rec.geometry, cfg.curvature)
    seconds["curvature"] = time.perf_counter() - t
    t = time.perf_counter()
    picture = render_coronal(rec.coronal, cfg.render)
    files = {CORONAL_PNG: picture.save(out_dir / CORONAL_PNG)}
    if cfg.annotated:
        annotated = render_coronal(rec.coronal, cfg.render, overlay_for(curvature))
        files[ANNOTATED_PNG] = annotated.save(out_dir / ANNOTATED_PNG)
    seconds["render"] = time.perf_counter() - t
    if cfg.save_volume:
        files[VOLUME_NPZ] = rec.volume.save(out_dir / VOLUME_NPZ)
    extra = {"coronal_annotated_png": ANNOTATED_PNG} if cfg.annotated else {}
    extra["curvature_json"] = CURVATURE_JSON
    report = imaging_report(
        curvature, rec.coronal, picture, coronal_file=CORONAL_PNG, extra_artifacts=extra, seconds=seconds
    )
    report["coverage"] = coverage_map(
        rec.tracking,
        curvature.tips.xy_mm[:, 1],
        curvature.tip_levels,
        cfg.curvature.levels or (),
    ).to_json()
    document = {
        **curvature.to_json(),
        "volume": {
            **rec.volume.grid.to_json(),
            "filled_voxels": rec.volume.filled_voxels,
            "hole_filled_voxels": rec.volume.hole_filled_voxels,
        },
        "frames": len(rec.tracking),
        "seconds": {k: round(v, 3) for k, v in seconds.items()},
    }
    path = out_dir / CURVATURE_JSON
    path.write_text(json.dumps(document, indent=2) + "\n")
    files[CURVATURE_JSON] = path
    return ImagingOutcome(rec, curvature, picture, report, files, seconds)


def analyse_directory(
    frames_dir: Path,
    out_dir: Path,
    config: ImagingConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> ImagingOutcome:
    """Reconstruct a ``sonospine.frames/1`` directory and measure it (see the module docstring)."""
    cfg = config or ImagingConfig()
    t = time.perf_counter()
    rec = reconstruct_directory(frames_dir, cfg.reconstruction, progress)
    outcome = analyse_reconstruction(rec, out_dir, cfg)
    outcome.seconds["total"] = time.perf_counter() - t
    outcome.report["imaging"]["seconds"]["total"] = round(outcome.seconds["total"], 3)
    return outcome
