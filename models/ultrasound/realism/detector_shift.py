"""The distribution shift of the shipped detector: the same held-out phantoms and poses, legacy vs physics frames.

``python -m models.ultrasound.realism.detector_shift [--phantoms 8] [--frames 40]`` draws held-out phantoms and
scan-like poses from the detector's own ``eval`` seed stream (:func:`models.detector.data.random_spec`,
``random_pose``), renders every pose with both image-formation models and scores the shipped detector on each
set with :func:`models.detector.evaluate.evaluate`. The detector was trained on legacy frames only, so the
physics column is expected to be worse: this is the table that retraining has to close. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from models.detector import SpinousProcessDetector
from models.detector.data import FrameSet, block_mean, is_visible, random_pose, random_spec
from models.detector.evaluate import evaluate
from models.phantom import build_phantom
from models.ultrasound.simulator import UltrasoundConfig, UltrasoundSimulator

_EVAL_STREAM = 2  # models.detector.data's "eval" split


def shifted_sets(seed: int, n_phantoms: int, per: int) -> dict[str, FrameSet]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, _EVAL_STREAM]))
    models = ("legacy", "physics")
    columns: dict[str, dict[str, list[object]]] = {m: {} for m in models}
    for p in range(n_phantoms):
        phantom = build_phantom(random_spec(rng, f"eval-{seed}-{p}"))
        sims = {m: UltrasoundSimulator(phantom, UltrasoundConfig(model=m)) for m in models}
        for _ in range(per):
            pose = random_pose(rng, sims["legacy"], scan_like=True)
            for m, sim in sims.items():
                frame = sim.render(pose.T_patient_probe, pose.force_n)
                sp = frame.spinous
                c = columns[m]
                for key, value in (
                    ("images", block_mean(frame.image)),
                    ("visible", is_visible(frame)),
                    ("col_px", sp.col_px if sp else np.nan),
                    ("row_px", sp.row_px if sp else np.nan),
                    ("half_width_mm", sp.half_width_mm if sp else 0.0),
                    ("force_n", pose.force_n),
                    ("phantom_index", p),
                ):
                    c.setdefault(key, []).append(value)
    return {
        m: FrameSet(
            images=np.stack(c["images"]),  # type: ignore[arg-type]
            visible=np.array(c["visible"]),
            col_px=np.array(c["col_px"]),
            row_px=np.array(c["row_px"]),
            half_width_mm=np.array(c["half_width_mm"]),
            force_n=np.array(c["force_n"]),
            phantom_index=np.array(c["phantom_index"]),
        )
        for m, c in columns.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phantoms", type=int, default=8)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    detector = SpinousProcessDetector.load_default(1)
    sets = shifted_sets(args.seed, args.phantoms, args.frames)
    out = {
        "phantoms": args.phantoms,
        "frames_per_phantom": args.frames,
        "seed": args.seed,
        "poses": "scan",
        **{m: evaluate(detector, frames).to_json() for m, frames in sets.items()},
    }
    json.dump(out, sys.stdout, indent=2)


if __name__ == "__main__":
    main()
