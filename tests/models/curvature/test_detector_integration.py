"""The curvature measurement fed by the real spinous-process detector (skipped until its shipped weights exist)."""

import pytest

from models.curvature.evaluation import EVALUATION_SET, curve_errors
from models.curvature.measure import measure_curvature
from models.phantom import build_phantom
from models.reconstruction.pipeline import reconstruct_frames
from models.reconstruction.simulate import SweepConfig, simulate_sweep

torch = pytest.importorskip("torch")
from models.detector.weights import DEFAULT_WEIGHTS  # noqa: E402

pytestmark = pytest.mark.skipif(
    not DEFAULT_WEIGHTS.exists(), reason=f"detector weights {DEFAULT_WEIGHTS.name} not shipped yet"
)


def test_angles_from_the_real_detector_meet_the_targets() -> None:
    from models.detector import SpinousProcessDetector

    detector = SpinousProcessDetector.load_default()
    errors = []
    for spec in (EVALUATION_SET[0], EVALUATION_SET[4]):  # a single and a double curve
        phantom = build_phantom(spec)
        batch = simulate_sweep(
            phantom, SweepConfig(step_mm=1.0, render_scale=0.5, margin_mm=10.0), detector=detector.detect
        )
        rec = reconstruct_frames(batch)
        errors += curve_errors(phantom, measure_curvature(rec.tracking, rec.coronal))
    assert all(e.measured is not None for e in errors)
    assert sum(abs(e.spa_error_deg) for e in errors) / len(errors) <= 3.0
    assert sum(abs(e.cobb_error_deg) for e in errors) / len(errors) <= 4.0
