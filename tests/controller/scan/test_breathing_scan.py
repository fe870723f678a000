"""A short closed-loop scan of a breathing patient who moves suddenly once (issue 13): the force holds, the sudden
movement is at most a warning, and the force tracking's phase lag at the breathing frequency is measured.

The patient breathes at the hard end of the issue's range (6 mm peak to peak at the skin, 20 breaths/min) and lifts
8 mm towards the probe near the end of the sweep: in 1.5 s (the module's scan) and in the issue's 0.4 s (the slow
test). The force bounds (RMS < 0.3 N, |error| < 1 N) hold over the sweep outside the sudden movement and the second
after it; the sudden movement itself must not stop the scan. Run with ``-s`` to print the figures
(docs/models/README.md, "Breathing and the force loop").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.job import JobTick
from controller.scan.plan import ScanPlan
from tests.controller.sim_parts import run_scan, sim_parts
from tests.models.phantom.conftest import BASE_SPEC

BREATH_AMPLITUDE_MM, BREATH_RATE_PER_MIN = 6.0, 20.0
SUDDEN_AT_S, SUDDEN_MM, SUDDEN_S = 27.0, 8.0, 1.5
SETTLE_S = 1.0  # after the sudden movement, excluded from the breathing bounds
# The issue's example, 8 mm in 0.4 s, peaks at 31 mm/s (37 mm/s with the breath): three times the near-patient speed
# cap. The probe rides it by yielding along its axis (a retreat the safety layer caps on its own, at 50 mm/s) while
# its motion across the axis stays under the near-patient cap (10 mm/s).
FAST_SUDDEN_S = 0.4
NEAR_PATIENT_CAP_MM_S = 10.0


@dataclass
class Run:
    ticks: list[JobTick]
    result: dict[str, object]
    motion: object


def _scan(folder: Path, sudden_s: float) -> Run:
    from models.phantom import build_phantom, parse_spec

    spec = {
        **BASE_SPEC,
        "breathing": {"amplitude_mm": BREATH_AMPLITUDE_MM, "rate_per_min": BREATH_RATE_PER_MIN, "phase_deg": 0.0},
        "sudden_movement": {"at_s": SUDDEN_AT_S, "amplitude_mm": SUDDEN_MM, "duration_s": sudden_s},
    }
    phantom = build_phantom(parse_spec(spec))
    phantom.save(folder)
    run = run_scan(ScanPlan(target_force_n=9.0, imaging="inline", sweep_limit_mm=30.0), sim_parts(folder))
    return Run(run.ticks, run.result, phantom.motion)


@pytest.fixture(scope="module")
def breathing_run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return _scan(tmp_path_factory.mktemp("breathing") / "phantom", SUDDEN_S)


def _sweep(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, force error, probe z in the world) over the sweep's ticks."""
    sweep = [t for t in run.ticks if t.state == "sweep" and t.force_n is not None and t.T_world_probe is not None]
    t = np.array([s.time_s for s in sweep])
    error = np.array([s.force_n - s.target_force_n for s in sweep])
    z = np.array([s.T_world_probe[2, 3] for s in sweep])
    return t, error, z


def _phasor(t: np.ndarray, signal: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude of ``signal`` at ``frequency_hz`` (least squares, with an offset and a quadratic trend)."""
    w, u = 2.0 * np.pi * frequency_hz, t - t.mean()
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t), u, u**2])
    (s, c, *_), *_ = np.linalg.lstsq(A, signal, rcond=None)
    return complex(s, c)  # s·sin + c·cos = |p| sin(wt + arg p)


def test_the_sudden_movement_happens_during_the_sweep(breathing_run: Run) -> None:
    t, _, _ = _sweep(breathing_run)
    two_breaths_s = 2.0 * 60.0 / BREATH_RATE_PER_MIN  # enough sweep before it for the phase-lag fit
    assert t[0] + two_breaths_s < SUDDEN_AT_S and t[-1] > SUDDEN_AT_S + SUDDEN_S + SETTLE_S, (t[0], t[-1])


def test_force_holds_while_the_patient_breathes(breathing_run: Run) -> None:
    t, error, _ = _sweep(breathing_run)
    calm = (t < SUDDEN_AT_S) | (t > SUDDEN_AT_S + SUDDEN_S + SETTLE_S)
    rms, worst = float(np.sqrt(np.mean(error[calm] ** 2))), float(np.abs(error[calm]).max())
    print(
        f"\nbreathing {BREATH_AMPLITUDE_MM} mm / {BREATH_RATE_PER_MIN}/min: "
        f"sweep force RMS {rms:.4f} N, max {worst:.4f} N"
    )
    assert rms < 0.3 and worst < 1.0


def test_the_sudden_movement_is_at_most_a_warning(breathing_run: Run) -> None:
    result = breathing_run.result
    assert result["state"] == "done"
    verdicts = {(e["rule"], e["verdict"]) for e in result["safety_events"]}
    assert not [v for v in verdicts if v[1] == "stop"], verdicts
    t, error, _ = _sweep(breathing_run)
    around = (t >= SUDDEN_AT_S) & (t <= SUDDEN_AT_S + SUDDEN_S + SETTLE_S)
    peak = float(np.abs(error[around]).max())
    speed = _probe_speed_mm_s(breathing_run, SUDDEN_AT_S, SUDDEN_AT_S + SUDDEN_S)
    print(
        f"\nsudden {SUDDEN_MM} mm in {SUDDEN_S} s: peak force error {peak:.3f} N, probe speed up to {speed:.1f} mm/s; "
        f"events {_events(result)}"
    )


def _events(result: dict[str, Any]) -> list[str]:
    """The scan's safety events as 'rule verdict at t s (value)', for the printed figures."""
    return [
        f"{e['rule']} {e['verdict']} at {e['time_s']:.2f} s ({e['value']:.4g} {e['unit']})"
        for e in result["safety_events"]
    ]


def _probe_speed_mm_s(run: Run, t0: float, t1: float) -> float:
    """Largest probe-tip speed in the world over [t0, t1], over 20 ms windows (as the safety layer measures it)."""
    ticks = [t for t in run.ticks if t.T_world_probe is not None and t0 <= t.time_s <= t1]
    p = np.array([t.T_world_probe[:3, 3] for t in ticks])
    return float(np.linalg.norm(p[20:] - p[:-20], axis=1).max() / 0.020 * 1e3)


def test_force_tracking_phase_lag_at_the_breathing_frequency(breathing_run: Run) -> None:
    t, error, z_m = _sweep(breathing_run)
    before = t < SUDDEN_AT_S
    t, error, z_m = t[before], error[before], z_m[before]
    f_hz = BREATH_RATE_PER_MIN / 60.0
    skin_mm = np.array([breathing_run.motion.displacement_mm(ti)[2] for ti in t])  # type: ignore[attr-defined]
    skin, probe, err = (_phasor(t, s, f_hz) for s in (skin_mm, 1e3 * z_m, error))
    lag_deg = float(np.degrees(np.angle(skin / probe)))
    gain = abs(probe) / abs(skin)
    err_phase_deg = float(np.degrees(np.angle(err / skin)))
    print(
        f"\nat {f_hz:.3f} Hz: skin {abs(skin):.3f} mm, probe {abs(probe):.3f} mm (gain {gain:.3f}), "
        f"probe lags the skin by {lag_deg:.2f}°; force error {abs(err):.4f} N at {err_phase_deg:.1f}° from the skin"
    )
    assert abs(skin) == pytest.approx(BREATH_AMPLITUDE_MM / 2.0, rel=0.02)  # the fit sees the breath
    assert gain == pytest.approx(1.0, abs=0.05)  # the probe rides the back
    assert -5.0 < lag_deg < 30.0
    assert abs(err) < 0.3


@dataclass
class Movement:
    """What the probe did over the sudden movement and the second after it."""

    peak_force_n: float
    peak_error_n: float
    across_mm_s: float  # fastest across the probe axis, 20 ms windows (as the safety layer measures)
    retreat_mm_s: float  # fastest along the probe axis away from the patient


def _movement(run: Run, sudden_s: float) -> Movement:
    poses, forces, errors = [], [], []
    for t in run.ticks:
        if (
            t.force_n is None
            or t.T_world_probe is None
            or not SUDDEN_AT_S <= t.time_s <= SUDDEN_AT_S + sudden_s + SETTLE_S
        ):
            continue
        poses.append(t.T_world_probe)
        forces.append(t.force_n)
        if t.state == "sweep" and t.target_force_n is not None:
            errors.append(abs(t.force_n - t.target_force_n))
    T = np.array(poses)
    p, out = T[:, :3, 3], -T[:, :3, 2]  # the tip and the probe's outward axis
    moved = p[20:] - p[:-20]
    along = np.einsum("ij,ij->i", moved, out[20:])
    across = np.linalg.norm(moved - along[:, None] * out[20:], axis=1)
    return Movement(
        peak_force_n=max(forces),
        peak_error_n=max(errors),
        across_mm_s=float(across.max() / 0.020 * 1e3),
        retreat_mm_s=float(along.max() / 0.020 * 1e3),
    )


@pytest.mark.slow
def test_the_issues_8mm_in_0_4s_is_ridden_through_with_the_force_held(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """The issue's target for its own example: the scan ends done, the sudden movement is at most a warning, the
    force bounds hold outside it, and the probe yields along its axis, not across it."""
    run = _scan(tmp_path_factory.mktemp("fast") / "phantom", FAST_SUDDEN_S)
    result: dict[str, Any] = run.result
    verdicts = {(e["rule"], e["verdict"]) for e in result["safety_events"]}
    moved = _movement(run, FAST_SUDDEN_S)
    t, error, _ = _sweep(run)
    calm = (t < SUDDEN_AT_S) | (t > SUDDEN_AT_S + FAST_SUDDEN_S + SETTLE_S)
    rms, worst = float(np.sqrt(np.mean(error[calm] ** 2))), float(np.abs(error[calm]).max())
    print(
        f"\n8 mm in {FAST_SUDDEN_S} s: {result['state']}, events {_events(result)}; during it peak force "
        f"{moved.peak_force_n:.2f} N (error {moved.peak_error_n:.3f} N), probe speed across its axis up to "
        f"{moved.across_mm_s:.1f} mm/s, retreat along it up to {moved.retreat_mm_s:.1f} mm/s; outside it sweep "
        f"force RMS {rms:.4f} N, max {worst:.4f} N"
    )
    assert result["state"] == "done", result["stop_reason"]
    assert not [v for v in verdicts if v[1] == "stop"], verdicts
    assert rms < 0.3 and worst < 1.0
    assert t[-1] > SUDDEN_AT_S + FAST_SUDDEN_S + SETTLE_S  # the sweep went on past the movement
    assert moved.across_mm_s < NEAR_PATIENT_CAP_MM_S
    assert moved.retreat_mm_s > 25.0  # the probe did ride the back up (its peak is 31 mm/s), it was not held
