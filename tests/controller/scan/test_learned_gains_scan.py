"""A scan with a gain model fitted from the fewest demonstrations a fit accepts runs to its end under the speed cap.

In a user trial such a model's scans were stopped for probe speed. The learned stiffness is anisotropic in world
axes, and applied to the whole position error it turned the tissue's indentation (the normal error, which the force
task rules) into a tangential push: 6.1 mm/s in the sweep against a 5 mm/s reference. The position task now
applies the gains to the error along the free directions only (controller.tasks.kernels.projected_pd).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from controller.guidance.lateral import LateralConfig
from controller.impedance.back import ParametricBack
from controller.impedance.demonstration import min_demonstrations
from controller.impedance.expert import SimulatedExpert
from controller.impedance.fit import fit_gains
from controller.impedance.gains_file import load_schedule, write_gains
from controller.impedance.speed import check_schedule
from controller.job import JobTick
from controller.scan.plan import ScanPlan
from tests.controller.sim_parts import run_scan, sim_parts


def _peak_speeds_mm_s(ticks: list[JobTick], window_s: float) -> dict[str, float]:
    """Per state, the largest tip displacement over ``window_s`` divided by it: how the safety monitor measures."""
    t = np.array([tick.time_s for tick in ticks])
    p = np.array([tick.T_world_probe[:3, 3] for tick in ticks])
    states = np.array([tick.state for tick in ticks])
    lag = max(1, round(window_s / float(np.median(np.diff(t)))))
    speed = 1e3 * np.linalg.norm(p[lag:] - p[:-lag], axis=1) / (t[lag:] - t[:-lag])
    return {s: float(speed[states[lag:] == s].max()) for s in set(states[lag:].tolist())}


@pytest.fixture(scope="module")
def learned_gains(tmp_path_factory: pytest.TempPathFactory) -> Path:
    demos = SimulatedExpert(back=ParametricBack(), seed=0).demonstrations(min_demonstrations())
    path = tmp_path_factory.mktemp("gains") / "gains.json"
    write_gains(fit_gains(demos), path)
    return path


def test_a_scan_with_a_four_demonstration_model_ends_without_a_speed_stop(
    phantom_dir: Path, learned_gains: Path
) -> None:
    assert min_demonstrations() == 4
    check = check_schedule(load_schedule(learned_gains))
    assert check.ok, check  # approval would accept it
    plan = ScanPlan(target_force_n=9.0, imaging="inline", sweep_limit_mm=25.0, gains_file=learned_gains)
    run = run_scan(plan, sim_parts(phantom_dir))
    job, ticks, result = run.job, run.ticks, run.result
    assert result["state"] == "done", result["stop_reason"]
    speed_events = [e for e in result["safety_events"] if e["rule"] == "probe_speed"]
    assert not [e for e in speed_events if e["verdict"] == "stop"]
    sweep_time = [t.time_s for t in ticks if t.state == "sweep"]
    assert not [e for e in speed_events if sweep_time[0] <= e["time_s"] <= sweep_time[-1]]  # not even a warning
    # The probe follows its reference (sweep and lateral corrections) within the amplification the model's damping
    # allows: 6.1 mm/s here before the fix, against this bound of 5.4 mm/s.
    lateral = LateralConfig().lateral_rate_mm_s(plan.speed_mm_s)
    reference_mm_s = math.hypot(plan.speed_mm_s, lateral)
    peak = _peak_speeds_mm_s(ticks, job.safety_config.motion.speed_window_s)
    assert peak["sweep"] <= check.speed_gain * reference_mm_s, peak
