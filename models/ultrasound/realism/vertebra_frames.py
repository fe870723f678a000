"""The stored pymust reference frames of a vertebra, and the detector scored on them beside the model's frames.

``python -m models.ultrasound.realism.vertebra_frames`` scores the shipped detectors (v1 ``load_default`` and the
v2 physics weights) on the ten stored pymust frames (``vertebra_frames.npz``, made by
:mod:`.make_vertebra_frames`) and on the legacy and physics model frames of the same ten poses, and prints JSON
(within 4 mm, median lateral error: :func:`models.detector.evaluate.evaluate`). ``--figure PATH`` writes one
pymust frame beside the physics model's frame of the same pose (the truth a green tick, the detector a red dot).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from models.detector import SpinousProcessDetector
from models.detector.data import FrameSet, block_mean
from models.detector.evaluate import EvalResult, evaluate
from models.detector.weights import DEFAULT_WEIGHTS, PHYSICS_V2_WEIGHTS
from models.phantom import build_phantom, parse_spec
from models.phantom.spec import EXAMPLE_SPEC
from models.ultrasound.realism.make_vertebra_frames import FRAMES_PATH
from models.ultrasound.simulator import UltrasoundConfig, UltrasoundSimulator

MODELS = ("legacy", "physics")


@dataclass(frozen=True)
class StoredFrames:
    """The ten frames (N, 480, 640) uint8 with their poses and the simulator's truth (640 × 480 pixels)."""

    images: np.ndarray
    T_patient_probe: np.ndarray  # (N, 4, 4) [m]
    force_n: np.ndarray
    level: np.ndarray
    col_px: np.ndarray
    row_px: np.ndarray
    half_width_mm: np.ndarray
    visible: np.ndarray
    seconds: np.ndarray
    n_scatterers: np.ndarray
    meta: dict[str, object]


def load_frames(path: Path = FRAMES_PATH) -> StoredFrames:
    with np.load(path) as d:
        return StoredFrames(
            images=d["images"],
            T_patient_probe=d["T_patient_probe"],
            force_n=d["force_n"],
            level=d["level"],
            col_px=d["col_px"],
            row_px=d["row_px"],
            half_width_mm=d["half_width_mm"],
            visible=d["visible"],
            seconds=d["seconds"],
            n_scatterers=d["n_scatterers"],
            meta=json.loads(str(d["meta"])),
        )


def frame_set(stored: StoredFrames, images: np.ndarray | None = None) -> FrameSet:
    """The frames (or other ``images`` of the same poses) as the detector's evaluation set."""
    full = stored.images if images is None else images
    return FrameSet(
        images=np.stack([block_mean(im) for im in full]),
        visible=stored.visible,
        col_px=stored.col_px,
        row_px=stored.row_px,
        half_width_mm=stored.half_width_mm,
        force_n=stored.force_n,
        phantom_index=np.zeros(len(full), dtype=int),
    )


def model_images(stored: StoredFrames, model: str) -> np.ndarray:
    """The image model's frames (``legacy`` or ``physics``) of the stored poses."""
    sim = UltrasoundSimulator(build_phantom(parse_spec(EXAMPLE_SPEC)), UltrasoundConfig(model=model))
    return np.stack(
        [sim.render(T, float(f)).image for T, f in zip(stored.T_patient_probe, stored.force_n, strict=True)]
    )


def shift_table(stored: StoredFrames) -> dict[str, dict[str, EvalResult]]:
    """weights name -> {"legacy", "physics", "pymust"} -> the detector's scores on the same ten poses."""
    images = {m: model_images(stored, m) for m in MODELS}
    images["pymust"] = stored.images
    out: dict[str, dict[str, EvalResult]] = {}
    for name, path in (("v1", DEFAULT_WEIGHTS), ("v2_physics", PHYSICS_V2_WEIGHTS)):
        detector = SpinousProcessDetector.load(path, 1)
        out[name] = {k: evaluate(detector, frame_set(stored, ims)) for k, ims in images.items()}
    return out


def figure(stored: StoredFrames, path: Path, index: int = 0) -> None:
    """pymust frame ``index`` (left) beside the physics model's frame of the same pose (right), half size."""
    detector = SpinousProcessDetector.load_default(1)
    model = model_images(
        StoredFrames(
            **{
                **stored.__dict__,
                "T_patient_probe": stored.T_patient_probe[index : index + 1],
                "force_n": stored.force_n[index : index + 1],
            }
        ),
        "physics",
    )[0]
    panels = []
    for im in (stored.images[index], model):
        rgb = Image.fromarray(im).convert("RGB")
        draw = ImageDraw.Draw(rgb)
        c, r = float(stored.col_px[index]), float(stored.row_px[index])
        draw.line([(c, r - 28), (c, r - 10)], fill=(0, 220, 0), width=3)  # the truth: a tick above the top
        d = detector.detect(im)
        if d.present:
            draw.ellipse([d.x_px - 6, d.y_px - 6, d.x_px + 6, d.y_px + 6], outline=(255, 40, 40), width=3)
        panels.append(rgb.resize((320, 240), Image.Resampling.BILINEAR))
    out = Image.new("RGB", (650, 240), (255, 255, 255))
    out.paste(panels[0], (0, 0))
    out.paste(panels[1], (330, 0))
    out.save(path, optimize=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", type=Path, help="write the pymust / model picture here instead")
    args = parser.parse_args()
    stored = load_frames()
    if args.figure:
        figure(stored, args.figure)
        return
    table = shift_table(stored)
    doc = {
        "frames": len(stored.images),
        "seconds_per_frame": float(np.median(stored.seconds)),
        "scatterers_per_frame": float(np.median(stored.n_scatterers)),
        **{w: {k: r.to_json() for k, r in cols.items()} for w, cols in table.items()},
    }
    json.dump(doc, sys.stdout, indent=2)


if __name__ == "__main__":
    main()
