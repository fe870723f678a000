"""``build_phantom(spec) -> Phantom``, and a phantom folder's files (``Phantom.save`` / ``load_phantom``).

A phantom folder holds:

- ``spec.json`` — the ``sonospine.phantom/1`` spec it was built from (building is deterministic, so this is the
  source of truth; ``load_phantom`` rebuilds from it and checks ``truth.json`` agrees),
- ``truth.json`` — ``sonospine.truth/1`` (mm, frame P; see :mod:`models.phantom.truth`),
- ``skin.obj`` — the skin as a triangle mesh in **metres** in frame P, a regular 4 × 5 mm grid (≈ 15k
  triangles), counter-clockwise seen from outside (+z); for PyBullet load it as a static concave mesh:
  ``createCollisionShape(GEOM_MESH, fileName=..., flags=GEOM_FORCE_CONCAVE_TRIMESH)``,
- ``skin_heightfield.npz`` — the same grid as arrays ``x_m (nx,)``, ``y_m (ny,)``, ``z_m (ny, nx)`` for a
  ``GEOM_HEIGHTFIELD`` or for plotting,
- ``bones.obj`` — every bone ellipsoid as a low-poly mesh (metres, frame P) for the 3-D scene,
- ``bones.json`` — the ellipsoids themselves (level, part, centre_mm, axes, semi_mm) for the simulator: the
  vertebrae's parts, the ribs (part ``rib``) and the sacrum and ilia (``sacrum``, ``sacral_crest``,
  ``iliac_crest``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import PhantomFilesError
from models.phantom.anatomy import LEVEL_NAMES, THORACIC, VertebraDimensions, rib_dimensions
from models.phantom.motion import PatientMotion
from models.phantom.pelvis import build_pelvis
from models.phantom.ribs import RibLocal, build_ribs
from models.phantom.shapes import Ellipsoid
from models.phantom.skin import SkinSurface, grid_triangles, write_obj
from models.phantom.spec import PhantomSpec, load_spec
from models.phantom.spine import VertebraPose, column_poses, level_dimensions
from models.phantom.tissue import ContactModel, TissueLayers
from models.phantom.truth import (
    CurveTruth,
    LevelTruth,
    Truth,
    coronal_tilt_deg,
    spinous_line_tilts_deg,
)
from models.phantom.vertebra import build_vertebra


@dataclass(frozen=True)
class Vertebra:
    """One vertebra of the phantom, placed in frame P [mm]."""

    level: str
    pose: VertebraPose
    dims: VertebraDimensions
    parts: tuple[Ellipsoid, ...]
    sp_tip_mm: np.ndarray  # (3,)

    @property
    def body(self) -> Ellipsoid:
        return next(p for p in self.parts if p.part == "body")


@dataclass(frozen=True)
class Rib:
    """One rib of the phantom, placed in frame P [mm] (see :mod:`models.phantom.ribs`)."""

    level: str
    side: str  # "left" | "right"
    parts: tuple[Ellipsoid, ...]
    head_mm: np.ndarray  # (3,) costovertebral joint
    tubercle_mm: np.ndarray  # (3,) costotransverse joint
    angle_mm: np.ndarray  # (3,) the rib's most posterior point


@dataclass(frozen=True)
class Phantom:
    """A patient: spine, soft tissue and skin, with its ground truth.

    Frame P (every array in this package): origin on the midline at the L5 spinous-process tip, x to the
    patient's RIGHT, y CRANIAL, z POSTERIOR (out of the back, towards the probe); the patient lies prone and
    the skin is a height field z = skin(x, y). Internally lengths are mm; the methods for the robot
    (``skin_height_m``, ``skin_normal``, ``contact_*``) take and give SI units.
    """

    spec: PhantomSpec
    vertebrae: tuple[Vertebra, ...]  # the spec's levels, cranial to caudal
    skin: SkinSurface
    layers: TissueLayers
    contact: ContactModel
    truth: Truth
    ribs: tuple[Rib, ...] = ()  # cranial to caudal, left then right
    pelvis: tuple[Ellipsoid, ...] = ()  # sacrum and iliac crests (when the levels reach L5)
    motion: PatientMotion = field(default_factory=lambda: PatientMotion(None, None, None))  # the sim world's

    # --- for the robot and guidance (SI) ---
    def skin_height_m(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Skin z [m] at (x, y) [m] in frame P; vectorised, broadcasts like numpy."""
        return self.skin.height_mm(np.asarray(x_m) * 1000.0, np.asarray(y_m) * 1000.0) / 1000.0

    def skin_normal(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """(..., 3) unit outward normal of the skin (pointing out of the back, +z-ish) at (x, y) [m]."""
        return self.skin.normal(np.asarray(x_m) * 1000.0, np.asarray(y_m) * 1000.0)

    @property
    def contact_stiffness_n_m(self) -> float:
        """Stiffness [N/m] of the back under the 80 × 15 mm probe face (see :mod:`models.phantom.tissue`)."""
        return self.contact.stiffness_n_m

    @property
    def contact_damping_n_s_m(self) -> float:
        """Damping [N·s/m] of the back under the probe face (k · 30 ms)."""
        return self.contact.damping_n_s_m

    # --- geometry ---
    @property
    def bones(self) -> tuple[Ellipsoid, ...]:
        """Every bone ellipsoid: the vertebrae's parts, then the ribs', then the pelvis (what the simulator images)."""
        return (
            tuple(p for v in self.vertebrae for p in v.parts)
            + tuple(p for r in self.ribs for p in r.parts)
            + self.pelvis
        )

    def vertebra(self, level: str) -> Vertebra:
        for v in self.vertebrae:
            if v.level == level:
                return v
        raise KeyError(f"level {level!r} is not in this phantom ({self.vertebrae[0].level}–{self.vertebrae[-1].level})")

    @property
    def y_range_mm(self) -> tuple[float, float]:
        """Cranio-caudal span of the spinous-process tips [mm]."""
        ys = [v.sp_tip_mm[1] for v in self.vertebrae]
        return float(min(ys)), float(max(ys))

    # --- files ---
    def save(self, folder: Path) -> Path:
        """Write the phantom folder (see the module docstring); returns ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "spec.json").write_text(json.dumps(self.spec.to_json_dict(), indent=2) + "\n")
        (folder / "truth.json").write_text(json.dumps(self.truth.to_json(), indent=2) + "\n")
        xs, ys, z = self.skin.grid()
        X, Y = np.meshgrid(xs, ys)
        vertices_m = np.column_stack([X.ravel(), Y.ravel(), z.ravel()]) / 1000.0
        write_obj(
            str(folder / "skin.obj"),
            vertices_m,
            grid_triangles(len(xs), len(ys)),
            f"SonoSpine phantom '{self.spec.name}': skin, metres, patient frame P (x right, y cranial, z posterior)",
        )
        np.savez_compressed(folder / "skin_heightfield.npz", x_m=xs / 1000.0, y_m=ys / 1000.0, z_m=z / 1000.0)
        self._write_bones(folder)
        return folder

    def _write_bones(self, folder: Path) -> None:
        sphere_v, sphere_f = _unit_sphere(rings=6, segments=10)
        vertices, faces, offset = [], [], 0
        records = []
        for e in self.bones:
            v = (sphere_v * e.semi_mm) @ e.axes.T + e.centre_mm
            vertices.append(v / 1000.0)
            faces.append(sphere_f + offset)
            offset += len(v)
            records.append(
                {
                    "level": e.level,
                    "part": e.part,
                    "centre_mm": e.centre_mm.round(4).tolist(),
                    "axes": e.axes.round(6).tolist(),
                    "semi_mm": e.semi_mm.round(4).tolist(),
                }
            )
        write_obj(
            str(folder / "bones.obj"),
            np.vstack(vertices),
            np.vstack(faces),
            f"SonoSpine phantom '{self.spec.name}': bones, metres, patient frame P",
        )
        (folder / "bones.json").write_text(json.dumps({"units": "mm", "frame": "P", "ellipsoids": records}) + "\n")


def _unit_sphere(rings: int, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A low-poly UV sphere: vertices (N, 3) and outward-facing triangles (M, 3)."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    T, F = np.meshgrid(theta, phi, indexing="ij")
    body = np.column_stack([(np.sin(T) * np.cos(F)).ravel(), (np.sin(T) * np.sin(F)).ravel(), np.cos(T).ravel()])
    vertices = np.vstack([[0.0, 0.0, 1.0], body, [0.0, 0.0, -1.0]])
    bottom = len(vertices) - 1
    faces = [[0, 1 + j, 1 + (j + 1) % segments] for j in range(segments)]
    for i in range(rings - 2):
        for j in range(segments):
            a, b = 1 + i * segments + j, 1 + i * segments + (j + 1) % segments
            faces += [[a, a + segments, b], [b, a + segments, b + segments]]
    last = 1 + (rings - 2) * segments
    faces += [[last + j, bottom, last + (j + 1) % segments] for j in range(segments)]
    return vertices, np.array(faces)


def build_phantom(spec: PhantomSpec) -> Phantom:
    """Build the phantom the spec describes; deterministic (the same spec gives the same phantom)."""
    dims = level_dimensions(spec)
    poses = column_poses(spec, dims)
    local = {name: build_vertebra(name, dims[name]) for name in LEVEL_NAMES}

    l5_tip = poses["L5"].R @ local["L5"].sp_tip_mm + poses["L5"].centre_mm
    offset = -np.array([poses["L5"].centre_mm[0], l5_tip[1], l5_tip[2]])

    all_vertebrae = {}
    for name in LEVEL_NAMES:
        pose = poses[name]
        t = pose.centre_mm + offset
        placed = VertebraPose(name, t, pose.R, pose.tilt_deg, pose.sagittal_deg, pose.axial_rotation_deg)
        parts = tuple(p.transformed(pose.R, t) for p in local[name].parts)
        all_vertebrae[name] = Vertebra(name, placed, dims[name], parts, pose.R @ local[name].sp_tip_mm + t)

    vertebrae = tuple(all_vertebrae[name] for name in spec.levels.names)
    ribs = tuple(
        _place_rib(local_rib, all_vertebrae[name].pose)
        for name in spec.rib_levels
        for local_rib in build_ribs(name, dims[name], rib_dimensions(name))
    )
    pelvis: tuple[Ellipsoid, ...] = ()
    if spec.pelvis and spec.levels.to == LEVEL_NAMES[-1]:
        l5 = all_vertebrae[LEVEL_NAMES[-1]].pose
        pelvis = tuple(p.transformed(l5.R, l5.centre_mm) for p in build_pelvis(dims[LEVEL_NAMES[-1]]))
    tips = np.array([v.sp_tip_mm for v in vertebrae])
    rotations = np.array([v.pose.axial_rotation_deg for v in vertebrae])
    thoracic = np.array([1.0 if v.level in THORACIC else 0.0 for v in vertebrae])
    skin = SkinSurface.over_tips(tips, rotations, thoracic, spec.tissue_depth_mm, spec.bmi)
    layers = TissueLayers.from_spec(spec.tissue_depth_mm, spec.bmi)
    contact = ContactModel.from_layers(layers)
    margin_mm = max(2.0, 0.5 * spec.tissue_depth_mm)
    ribs = tuple(
        Rib(b.level, b.side, _under_skin(b.parts, skin, margin_mm), b.head_mm, b.tubercle_mm, b.angle_mm) for b in ribs
    )
    pelvis = _under_skin(pelvis, skin, margin_mm)
    motion = PatientMotion.from_spec(spec)
    truth = _measure_truth(spec, vertebrae, layers, contact)
    truth = Truth(truth.name, truth.levels, truth.curves, {**truth.extras, **_skeleton_truth(ribs, pelvis, motion)})
    return Phantom(spec, vertebrae, skin, layers, contact, truth, ribs, pelvis, motion)


def _posterior_point_mm(e: Ellipsoid) -> np.ndarray:
    """The ellipsoid's most posterior point (its support point along +z)."""
    M = e.axes * e.semi_mm
    v = M.T @ np.array([0.0, 0.0, 1.0])
    return e.centre_mm + M @ v / np.linalg.norm(v)


def _under_skin(parts: tuple[Ellipsoid, ...], skin: SkinSurface, margin_mm: float) -> tuple[Ellipsoid, ...]:
    """The parts, each moved anteriorly (−z) as far as needed to stay ``margin_mm`` under the skin.

    The skin is built over the spinous processes only; over a thin, lean back (5 mm, BMI 12: a tight transverse
    curvature) or a steep lordosis the ribs' arcs and the sacrum's apex would otherwise come out through it. The
    default phantoms (20 mm) are untouched (tests/models/phantom/test_skeleton.py)."""
    out = []
    for e in parts:
        p = _posterior_point_mm(e)
        excess = p[2] - (float(skin.height_mm(p[0], p[1])) - margin_mm)
        out.append(
            e if excess <= 0 else Ellipsoid(e.level, e.part, e.centre_mm - [0.0, 0.0, excess], e.axes, e.semi_mm)
        )
    return tuple(out)


def _place_rib(rib: RibLocal, pose: VertebraPose) -> Rib:
    def to_p(v: np.ndarray) -> np.ndarray:
        return pose.R @ v + pose.centre_mm

    parts = tuple(p.transformed(pose.R, pose.centre_mm) for p in rib.parts)
    side = "right" if rib.side > 0 else "left"
    return Rib(pose.level, side, parts, to_p(rib.head_mm), to_p(rib.tubercle_mm), to_p(rib.angle_mm))


def _skeleton_truth(ribs: tuple[Rib, ...], pelvis: tuple[Ellipsoid, ...], motion: PatientMotion) -> dict[str, Any]:
    def r(v: np.ndarray) -> list[float]:
        return [round(float(x), 4) for x in v]

    crests = [e for e in pelvis if e.part == "iliac_crest"]
    return {
        "ribs": [
            {
                "level": b.level,
                "side": b.side,
                "head_mm": r(b.head_mm),
                "tubercle_mm": r(b.tubercle_mm),
                "angle_mm": r(b.angle_mm),
            }
            for b in ribs
        ],
        "pelvis": None
        if not pelvis
        else {
            "sacrum_segments": sum(1 for e in pelvis if e.part == "sacrum"),
            "iliac_crest_top_y_mm": round(max(float(e.centre_mm[1] + e.semi_mm[1]) for e in crests), 4),
        },
        "motion": motion.to_json(),
    }


def _measure_truth(
    spec: PhantomSpec, vertebrae: tuple[Vertebra, ...], layers: TissueLayers, contact: ContactModel
) -> Truth:
    levels = []
    for v in vertebrae:
        tilt = coronal_tilt_deg(v.body.axes[:, 1])  # endplates are parallel: upper = lower
        levels.append(
            LevelTruth(
                v.level, v.sp_tip_mm, v.body.centre_mm, tilt, tilt, v.pose.axial_rotation_deg, v.pose.sagittal_deg
            )
        )
    sp_tilts = dict(
        zip([v.level for v in vertebrae], spinous_line_tilts_deg([v.sp_tip_mm for v in vertebrae]), strict=True)
    )
    by_name = {lv.name: lv for lv in levels}
    curves = tuple(
        CurveTruth(
            c.upper,
            c.lower,
            by_name[c.upper].upper_endplate_tilt_deg - by_name[c.lower].lower_endplate_tilt_deg,
            sp_tilts[c.upper] - sp_tilts[c.lower],
        )
        for c in spec.curves
    )
    extras: dict[str, Any] = {
        "units": "mm",
        "skin_mesh": "skin.obj (metres, frame P)",
        "tissue": {"tissue_depth_mm": layers.tissue_depth_mm, "fat_mm": round(layers.fat_mm, 3), "bmi": spec.bmi},
        "contact": {
            "stiffness_n_m": round(contact.stiffness_n_m, 2),
            "damping_n_s_m": round(contact.damping_n_s_m, 3),
            "ridge_stiffness_n_m": round(contact.ridge_stiffness_n_m, 2),
            "paraspinal_stiffness_n_m": round(contact.paraspinal_stiffness_n_m, 2),
        },
    }
    return Truth(spec.name, tuple(levels), curves, extras)


def load_phantom(folder: Path) -> Phantom:
    """Rebuild the phantom saved in ``folder`` from its ``spec.json`` and check ``truth.json`` agrees."""
    folder = Path(folder)
    spec_path = folder / "spec.json"
    if not spec_path.exists():
        raise PhantomFilesError(
            f"{folder} is not a phantom folder: spec.json is missing (make one with `sonospine phantom make`)"
        )
    phantom = build_phantom(load_spec(spec_path))
    truth_path = folder / "truth.json"
    if truth_path.exists():
        stored = json.loads(truth_path.read_text())
        rebuilt = phantom.truth.to_json()
        stored_tips = [lv["sp_tip_mm"] for lv in stored.get("levels", [])]
        rebuilt_tips = [lv["sp_tip_mm"] for lv in rebuilt["levels"]]
        if len(stored_tips) != len(rebuilt_tips) or not np.allclose(stored_tips, rebuilt_tips, atol=1e-3):
            raise PhantomFilesError(
                f"{truth_path} does not match {spec_path} as built by this version; "
                "re-create the folder with `sonospine phantom make`"
            )
    return phantom
