"""What a scan's job puts in front of the arm, for the scene: where the robot's base is and what it touches.

The worker's ``Start`` command names the job and its parameters; from those the scene knows the robot's base
(the same ``base_xyz_m`` the job gives its ``ArmModel``), the probe orientation to assume when the job reports
positions only (the board experiment's R_d), and the surface to draw: the board, or the phantom's skin mesh
(``skin.obj`` of the phantom folder) placed where the scan job lays the patient.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import trimesh

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Surface:
    name: str
    vertices: npt.NDArray[np.float32]  # (V, 3) [m] in the world frame
    faces: npt.NDArray[np.uint32]
    color: tuple[int, int, int]


@dataclass(frozen=True)
class JobGeometry:
    base_xyz_m: tuple[float, float, float]
    R_world_probe_default: FloatArray | None  # used when telemetry gives the probe's position only
    surface: Surface | None


def _board(params: dict[str, Any]) -> JobGeometry:
    from controller.experiments.board import R_DESIRED, BoardConfig

    defaults = BoardConfig()
    x_m, _, z_m = defaults.start_m
    # As BoardExperiment.start builds it: face at the start point's x, 4 cm thick, 0.3 × 0.6 m, 15 cm above start.
    box = trimesh.creation.box(extents=(0.04, 0.3, 0.6))
    box.apply_translation((x_m + 0.02, 0.0, z_m + 0.15))
    surface = Surface("board", box.vertices.astype(np.float32), box.faces.astype(np.uint32), (205, 170, 125))
    bx, by, bz = defaults.base_xyz_m
    return JobGeometry((bx, by, bz), R_DESIRED.copy(), surface)


def _skin(params: dict[str, Any]) -> JobGeometry:
    folder = params.get("phantom_dir")
    origin = params.get("patient_origin_world_m")
    if origin is None:
        from controller.world.config import PATIENT_ORIGIN_WORLD_M

        origin = PATIENT_ORIGIN_WORLD_M
    surface = None
    skin = Path(folder) / "skin.obj" if folder else None
    if skin is not None and skin.is_file():
        mesh = trimesh.load_mesh(skin, process=True)
        vertices = np.asarray(mesh.vertices, dtype=np.float64) + np.asarray(origin, dtype=np.float64)
        surface = Surface("skin", vertices.astype(np.float32), np.asarray(mesh.faces, dtype=np.uint32), (231, 190, 165))
    return JobGeometry((0.0, 0.0, 0.0), None, surface)


def teach_geometry(skin_obj: Path, T_world_patient: FloatArray) -> JobGeometry:
    """A teach session's scene: the simulated arm at the origin over the skin corridor it is guided on."""
    mesh = trimesh.load_mesh(skin_obj, process=True)
    vertices = np.asarray(mesh.vertices, dtype=np.float64) @ T_world_patient[:3, :3].T + T_world_patient[:3, 3]
    surface = Surface("skin", vertices.astype(np.float32), np.asarray(mesh.faces, dtype=np.uint32), (231, 190, 165))
    return JobGeometry((0.0, 0.0, 0.0), None, surface)


def geometry_for(job: str, params: dict[str, Any]) -> JobGeometry:
    """The scene geometry of a job; unknown jobs get a bare arm at the origin (nothing is guessed)."""
    if job == "board":
        return _board(params)
    if job == "scan":
        return _skin(params)
    return JobGeometry((0.0, 0.0, 0.0), None, None)
