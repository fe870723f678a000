"""Training and evaluation data drawn from random phantoms and random probe poses (all seeded).

Phantoms: levels mostly T1–L5; 0–2 curves (thoracic, thoracolumbar, lumbar or a double curve) with |Cobb|
8–60°; tissue depth 10–45 mm; BMI 17–35; kyphosis 10–50°, lordosis 15–55°; vertebra size ×0.85–1.15.
Poses: anywhere along the spine (a quarter aimed midway between neighbouring tips, so both on and between
spinous processes), lateral offset ~ N(0, 10 mm)
(10 % uniform ±45 mm), tilts ~ N(0, 4–5°), yaw ~ N(0, 4°), force 4–20 N (20 %: 0.5–4 N), the probe pressed in
by force / contact stiffness.

Label: a spinous process is *visible* when the simulator reports one in the plane (unoccluded, inside the
image), its scanline is coupled and the force gives at least a quarter of the signal. Each sample stores the
4 × 4 block-averaged image (120 × 160, the network's input) and the label in 640 × 480 pixel coordinates.
Training and evaluation phantoms come from different seed streams (``split``), so they never coincide.

World (``recipe``, :mod:`models.detector.randomise`): the default is the v1 recipe (legacy image formation,
fixed scanner). ``WorldRecipe(world="physics")`` images the same phantoms and poses with the physics model;
``randomise=True`` draws the image-formation model and scanner settings per phantom and perturbs every frame.
Those draws come from their own seed stream, so phantoms and poses are the same whatever the recipe.
``condition="degraded"``: thick tissue (35–45 mm), low force (0.5–3 N), low gain (−12…−6 dB) and strong
attenuation (0.7–0.9 dB/cm/MHz, so bone shadows and the deep field go dark) — the hard end of a real scan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from models.detector.randomise import WorldRecipe, perturb_frame, random_perturbation, random_scanner
from models.errors import SpecError
from models.phantom import PhantomSpec, build_phantom, parse_spec
from models.ultrasound import UltrasoundFrame, UltrasoundSimulator
from models.ultrasound.poses import probe_pose_pressed
from models.ultrasound.simulator import UltrasoundConfig

_SPLITS = {"train": 0, "val": 1, "eval": 2, "ci": 3}
_RANDOMISE_STREAM = 0xD0  # the recipe's draws: apart from the phantoms' and poses' stream
CONDITIONS = ("normal", "degraded")
_DEGRADED_DEPTH_MM = (35.0, 45.0)
_DEGRADED_FORCE_N = (0.5, 3.0)


@dataclass(frozen=True)
class FrameSet:
    """N samples: images (N, 120, 160) uint8, label arrays (N,) in 640 × 480 pixel coordinates."""

    images: np.ndarray
    visible: np.ndarray  # bool: a spinous process can be seen
    col_px: np.ndarray  # nan when none in the plane
    row_px: np.ndarray
    half_width_mm: np.ndarray  # 0 when none in the plane
    force_n: np.ndarray
    phantom_index: np.ndarray

    def __len__(self) -> int:
        return len(self.images)


def _curves(rng: np.random.Generator) -> list[dict[str, object]]:
    kind = rng.choice(["none", "thoracic", "thoracolumbar", "lumbar", "double"], p=[0.12, 0.33, 0.15, 0.12, 0.28])
    sign = float(rng.choice([-1.0, 1.0]))

    def cobb() -> float:
        return float(np.round(rng.uniform(8.0, 60.0), 1))

    if kind == "none":
        return []
    if kind == "thoracic":
        return [{"upper": f"T{rng.integers(3, 8)}", "lower": f"T{rng.integers(10, 13)}", "cobb_deg": sign * cobb()}]
    if kind == "thoracolumbar":
        return [{"upper": f"T{rng.integers(7, 11)}", "lower": f"L{rng.integers(2, 5)}", "cobb_deg": sign * cobb()}]
    if kind == "lumbar":
        return [{"upper": f"T{rng.integers(11, 13)}", "lower": f"L{rng.integers(3, 6)}", "cobb_deg": sign * cobb()}]
    shared = f"T{rng.integers(10, 13)}"
    return [
        {"upper": f"T{rng.integers(4, 7)}", "lower": shared, "cobb_deg": sign * cobb()},
        {"upper": shared, "lower": f"L{rng.integers(3, 5)}", "cobb_deg": -sign * cobb()},
    ]


def random_spec(
    rng: np.random.Generator, name: str, tissue_depth_mm: tuple[float, float] = (10.0, 45.0)
) -> PhantomSpec:
    """A random, valid phantom spec (tissue depth uniform in ``tissue_depth_mm``)."""
    curves = _curves(rng)
    for c in curves:
        c["apex_rotation_deg"] = float(rng.uniform(0.0, 0.35)) * abs(float(c["cobb_deg"]))  # type: ignore[arg-type]
    return parse_spec(
        {
            "schema": "sonospine.phantom/1",
            "name": name,
            "levels": {"from": "T1", "to": "L5"},
            "curves": curves,
            "tissue_depth_mm": float(rng.uniform(*tissue_depth_mm)),
            "bmi": float(rng.uniform(17.0, 35.0)),
            "seed": int(rng.integers(0, 2**31)),
            "kyphosis_deg": float(rng.uniform(10.0, 50.0)),
            "lordosis_deg": float(rng.uniform(15.0, 55.0)),
            "vertebra_scale": float(rng.uniform(0.85, 1.15)),
        }
    )


@dataclass(frozen=True)
class PoseSample:
    T_patient_probe: np.ndarray
    force_n: float


def random_pose(
    rng: np.random.Generator, sim: UltrasoundSimulator, *, scan_like: bool = False, force_n: float | None = None
) -> PoseSample:
    """A probe pose somewhere along the phantom's spine. ``scan_like`` narrows it to closed-loop scanning
    conditions (offset ≤ 25 mm, tilts ≤ 8°, force 4–15 N). ``force_n`` replaces the drawn force (the draw is
    still made, so the generator's stream does not depend on it)."""
    phantom = sim.phantom
    y_lo, y_hi = phantom.y_range_mm
    y = float(rng.uniform(y_lo - 5.0, y_hi + 5.0))
    if rng.random() < 0.25:  # aim between two neighbouring tips, where the gaps between vertebrae are
        tips = sorted(v.sp_tip_mm[1] for v in phantom.vertebrae)
        k = int(rng.integers(0, len(tips) - 1))
        y = float((tips[k] + tips[k + 1]) / 2.0 + rng.normal(0.0, 2.0))
    x_mid, _ = phantom.skin.midline_mm(np.array(y))
    if scan_like:
        offset = float(np.clip(rng.normal(0.0, 8.0), -25.0, 25.0))
        tilts = np.clip(rng.normal(0.0, 3.0, size=3), -8.0, 8.0)
        force = float(rng.uniform(4.0, 15.0))
    else:
        offset = (
            float(rng.uniform(-45.0, 45.0)) if rng.random() < 0.1 else float(np.clip(rng.normal(0.0, 10.0), -35, 35))
        )
        tilts = np.clip(rng.normal(0.0, [4.0, 5.0, 4.0]), [-12.0, -15.0, -12.0], [12.0, 15.0, 12.0])
        force = float(rng.uniform(0.5, 4.0)) if rng.random() < 0.2 else float(rng.uniform(4.0, 20.0))
    if force_n is not None:
        force = float(force_n)
    return PoseSample(probe_pose_pressed(phantom, float(x_mid) + offset, y, force, tilts), force)


def is_visible(frame: UltrasoundFrame) -> bool:
    """The training/evaluation label: a spinous process can be seen in this frame (see the module docstring)."""
    sp = frame.spinous
    if sp is None or frame.force_factor < 0.25:
        return False
    col = int(np.clip(round(sp.col_px), 0, len(frame.coupled_columns) - 1))
    return bool(frame.coupled_columns[col])


def block_mean(image_u8: np.ndarray) -> np.ndarray:
    """(480, 640) uint8 -> (120, 160) uint8 of 4 × 4 block means (what the network sees)."""
    h, w = image_u8.shape
    return image_u8.reshape(h // 4, 4, w // 4, 4).mean(axis=(1, 3)).round().astype(np.uint8)


def make_frames(
    split: str,
    seed: int,
    n_phantoms: int,
    frames_per_phantom: int,
    *,
    scan_like: bool = False,
    recipe: WorldRecipe | None = None,
    condition: str = "normal",
    progress: Callable[[int], None] | None = None,
) -> FrameSet:
    """Render ``n_phantoms × frames_per_phantom`` labelled samples from the ``split``'s own phantoms, formed as
    ``recipe`` says (default: the v1 recipe) under ``condition`` (``normal`` or ``degraded``)."""
    if split not in _SPLITS:
        raise SpecError(f"split={split!r} is not a data split; allowed: {', '.join(_SPLITS)}")
    if condition not in CONDITIONS:
        raise SpecError(f"condition={condition!r} is not a data condition; allowed: {', '.join(CONDITIONS)}")
    recipe = recipe or WorldRecipe()
    degraded = condition == "degraded"
    rng = np.random.default_rng(np.random.SeedSequence([seed, _SPLITS[split]]))
    aux = np.random.default_rng(np.random.SeedSequence([seed, _SPLITS[split], _RANDOMISE_STREAM]))
    depth_mm = _DEGRADED_DEPTH_MM if degraded else (10.0, 45.0)
    images, visible, cols, rows, widths, forces, index = [], [], [], [], [], [], []
    for p in range(n_phantoms):
        spec = random_spec(rng, f"{split}-{seed}-{p}", tissue_depth_mm=depth_mm)
        config = _degraded_scanner(aux, recipe) if degraded else random_scanner(aux, recipe)
        sim = UltrasoundSimulator(build_phantom(spec), config)
        for _ in range(frames_per_phantom):
            force = float(aux.uniform(*_DEGRADED_FORCE_N)) if degraded else None
            pose = random_pose(rng, sim, scan_like=scan_like, force_n=force)
            frame = sim.render(pose.T_patient_probe, pose.force_n)
            sp = frame.spinous
            image = perturb_frame(frame.image, random_perturbation(aux, recipe), aux)
            images.append(block_mean(image))
            visible.append(is_visible(frame))
            cols.append(sp.col_px if sp else np.nan)
            rows.append(sp.row_px if sp else np.nan)
            widths.append(sp.half_width_mm if sp else 0.0)
            forces.append(pose.force_n)
            index.append(p)
        if progress is not None:
            progress(frames_per_phantom)
    return FrameSet(
        images=np.stack(images),
        visible=np.array(visible),
        col_px=np.array(cols),
        row_px=np.array(rows),
        half_width_mm=np.array(widths),
        force_n=np.array(forces),
        phantom_index=np.array(index),
    )


def _degraded_scanner(rng: np.random.Generator, recipe: WorldRecipe) -> UltrasoundConfig:
    """The degraded condition's scanner: the recipe's model with low gain and strong attenuation."""
    return UltrasoundConfig(
        model=recipe.world,
        gain_db=float(rng.uniform(-12.0, -6.0)),
        attenuation_db_per_cm_mhz=float(rng.uniform(0.7, 0.9)),
    )
