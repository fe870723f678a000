"""The weights in the package pass a small accuracy check on held-out phantoms (full 640 × 480 path)."""

import numpy as np
import pytest

from models.detector import DEFAULT_WEIGHTS, SpinousProcessDetector
from models.detector.data import is_visible, random_pose, random_spec
from models.phantom import build_phantom
from models.ultrasound import SP_VISIBLE_HALF_WIDTH_MM, UltrasoundSimulator


@pytest.fixture(scope="module")
def detector() -> SpinousProcessDetector:
    return SpinousProcessDetector.load_default(num_threads=1)


def test_shipped_weights_are_small_and_carry_their_provenance(detector: SpinousProcessDetector) -> None:
    assert DEFAULT_WEIGHTS.stat().st_size <= 20 * 1024 * 1024
    assert (DEFAULT_WEIGHTS.parent / "MODEL_CARD.md").exists()
    assert "sonospine detector train" in detector.meta["command"]
    assert 0.2 <= detector.threshold <= 0.9


def test_shipped_weights_find_spinous_processes_on_unseen_phantoms(detector: SpinousProcessDetector) -> None:
    rng = np.random.default_rng(np.random.SeedSequence([2024, 99]))  # a stream no training split uses
    errors, hits, present, false_alarms, between = [], 0, 0, 0, 0
    for p in range(3):
        sim = UltrasoundSimulator(build_phantom(random_spec(rng, f"ci-{p}")))
        for _ in range(20):
            pose = random_pose(rng, sim, scan_like=True)
            frame = sim.render(pose.T_patient_probe, pose.force_n)
            d = detector.detect(frame.image)
            sp = frame.spinous
            if sp is None:
                between += 1
                false_alarms += d.present
            elif is_visible(frame) and sp.half_width_mm >= SP_VISIBLE_HALF_WIDTH_MM:
                present += 1
                err = abs(d.lateral_offset_mm - sp.lateral_mm)
                if d.present:
                    errors.append(err)
                    hits += err <= 4.0
    assert present >= 30 and between >= 3
    assert hits / present >= 0.9
    assert float(np.median(errors)) <= 1.5
    assert false_alarms / between <= 0.2
