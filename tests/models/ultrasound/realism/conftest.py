"""Synthetic media for the realism suite: the physics imager on scenes whose physics can be computed by hand."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from models.ultrasound import UltrasoundConfig
from models.ultrasound.physics import PhysicsImager, PhysicsParameters, RayMedium
from models.ultrasound.scatterers import scatterer_field

SILENT_DB = -300.0  # a backscatter / noise level that contributes nothing


def imager(
    *,
    aperture_mm: float = 80.0,
    depth_mm: float = 60.0,
    line_pitch_mm: float = 0.25,
    sample_mm: float = 0.125,
    speckle: bool = True,
    noise: bool = True,
    structure_db: float = 0.0,
    config: UltrasoundConfig | None = None,
) -> PhysicsImager:
    params: PhysicsParameters = (
        config or UltrasoundConfig(model="physics", structure_db=structure_db)
    ).physics_parameters()
    if not speckle:
        params = replace(params, muscle_backscatter_db=SILENT_DB, noise_db=SILENT_DB)
    if not noise:
        params = replace(params, noise_db=SILENT_DB)
    n_lines = round(aperture_mm / line_pitch_mm)
    n_samples = round(depth_mm / sample_mm)
    return PhysicsImager(
        params,
        scatterer_field(0),
        np.array([11, 22, 33]),
        aperture_mm,
        depth_mm,
        line_pitch_mm,
        sample_mm,
        (n_samples, n_lines),
    )


def muscle_medium(
    n_lines: int, slabs: list[tuple[float, float, float]] | None = None, points: np.ndarray | None = None
) -> RayMedium:
    """Muscle from the face down (the face inside the tissue) with flat bone slabs (entry, exit, cos incidence)."""
    slabs = slabs or []
    shape = (len(slabs), n_lines)
    bone_in, bone_out, bone_cos = np.full(shape, np.inf), np.full(shape, np.inf), np.zeros(shape)
    for k, (t_in, t_out, cos) in enumerate(slabs):
        bone_in[k], bone_out[k], bone_cos[k] = t_in, t_out, cos
    return RayMedium(
        skin_mm=np.full(n_lines, -10.0),
        dermis_mm=0.0,
        fascia_mm=np.full(n_lines, -5.0),
        bone_in_mm=bone_in,
        bone_out_mm=bone_out,
        bone_cos=bone_cos,
        coupled=np.ones(n_lines, dtype=bool),
        points=points,
    )


def faces(im: PhysicsImager, y_mm: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Line origins (probe at height 100 mm looking down -z, lines along x, at elevation y) and the beam direction."""
    x = im.line_x_mm
    return np.stack([x, np.full_like(x, y_mm), np.full_like(x, 100.0)], axis=1), np.array([0.0, 0.0, -1.0])
