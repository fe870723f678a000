from dataclasses import dataclass

import pytest

from models.curvature.evaluation import EVALUATION_SET, CurveError, curve_errors
from models.curvature.measure import CurvatureResult, measure_curvature
from models.phantom import Phantom, build_phantom
from models.reconstruction.pipeline import Reconstruction, reconstruct_frames
from models.reconstruction.simulate import SweepConfig, simulate_sweep

# Most tests run the evaluation set at a reduced sampling to keep the suite short: 1 mm between frames (the real
# scan: 0.3 mm) rendered at half resolution. test_full_scan.py runs one phantom at the real sampling.
REDUCED = SweepConfig(step_mm=1.0, render_scale=0.5, margin_mm=10.0)


@dataclass(frozen=True)
class Evaluated:
    phantom: Phantom
    reconstruction: Reconstruction
    result: CurvatureResult
    errors: list[CurveError]


@pytest.fixture(scope="session")
def evaluated() -> list[Evaluated]:
    out = []
    for spec in EVALUATION_SET:
        phantom = build_phantom(spec)
        rec = reconstruct_frames(simulate_sweep(phantom, REDUCED))
        result = measure_curvature(rec.tracking, rec.coronal)
        out.append(Evaluated(phantom, rec, result, curve_errors(phantom, result)))
    return out
