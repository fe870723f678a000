"""The shipped physics-world weights (v2) on unseen physics-world phantoms, full 640 × 480 path, beside v1."""

from dataclasses import dataclass

import numpy as np
import pytest

from models.detector import DEFAULT_WEIGHTS, PHYSICS_V2_WEIGHTS, SpinousProcessDetector
from models.detector.data import is_visible, random_pose, random_spec
from models.phantom import build_phantom
from models.ultrasound import SP_VISIBLE_HALF_WIDTH_MM
from models.ultrasound.simulator import UltrasoundConfig, UltrasoundSimulator

PHANTOMS, FRAMES = 6, 20
V2_WITHIN_4MM_BOUND = 0.90  # measured 0.958 (92 of 96 present frames); v1 0.875 on the same frames


@dataclass(frozen=True)
class Score:
    within_4mm: float
    false_rate: float
    present: int
    between: int


@pytest.fixture(scope="module")
def scores() -> dict[str, Score]:
    detectors = {
        "v1": SpinousProcessDetector.load(DEFAULT_WEIGHTS, num_threads=1),
        "v2": SpinousProcessDetector.load(PHYSICS_V2_WEIGHTS, num_threads=1),
    }
    rng = np.random.default_rng(np.random.SeedSequence([2025, 98]))  # a stream no training split uses
    hits = dict.fromkeys(detectors, 0)
    false_alarms = dict.fromkeys(detectors, 0)
    present = between = 0
    for p in range(PHANTOMS):
        sim = UltrasoundSimulator(build_phantom(random_spec(rng, f"ci-v2-{p}")), UltrasoundConfig(model="physics"))
        for _ in range(FRAMES):
            pose = random_pose(rng, sim, scan_like=True)
            frame = sim.render(pose.T_patient_probe, pose.force_n)
            sp = frame.spinous
            counted = sp is not None and is_visible(frame) and sp.half_width_mm >= SP_VISIBLE_HALF_WIDTH_MM
            present += counted
            between += sp is None
            for name, detector in detectors.items():
                d = detector.detect(frame.image)
                if sp is None:
                    false_alarms[name] += d.present
                elif counted and d.present:
                    hits[name] += abs(d.lateral_offset_mm - sp.lateral_mm) <= 4.0
    return {
        name: Score(hits[name] / max(present, 1), false_alarms[name] / max(between, 1), present, between)
        for name in detectors
    }


def test_v2_weights_are_small_and_carry_their_recipe() -> None:
    assert PHYSICS_V2_WEIGHTS.stat().st_size <= 1.5 * 1024 * 1024
    detector = SpinousProcessDetector.load(PHYSICS_V2_WEIGHTS, num_threads=1)
    assert "--world physics --randomise" in detector.meta["command"]
    assert detector.meta["seed"] == 0
    assert 0.2 <= detector.threshold <= 0.9


def test_v2_finds_spinous_processes_in_the_physics_world(scores: dict[str, Score]) -> None:
    v2 = scores["v2"]
    assert v2.present >= 40 and v2.between >= 5
    assert v2.within_4mm >= V2_WITHIN_4MM_BOUND
    assert v2.false_rate <= 0.2


def test_v2_beats_v1_on_physics_frames(scores: dict[str, Score]) -> None:
    assert scores["v2"].within_4mm > scores["v1"].within_4mm
