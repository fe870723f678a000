"""``sonospine bench safety``: cost of the safety layer's per-tick check and of the command filter."""

from __future__ import annotations

import json
import statistics
import time

import numpy as np
import typer

from controller.robots.base import Observation
from controller.safety import CommandFilter, FilterLimits, SafetyConfig, SafetyMonitor

bench = typer.Typer()

# The Section IV-A start pose: probe axis along world +x, tip at [0.6, 0, 0.6] m.
_R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
_Q = np.array([0.0, -0.5, -0.5, 0.0, 0.5, 0.0])


def _observations(n: int, dt_s: float) -> list[Observation]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        T = np.eye(4)
        T[:3, :3] = _R
        T[:3, 3] = (0.6, 0.0, 0.6 + 0.008 * dt_s * k)  # sweeping at 8 mm/s
        wrench = np.array([-5.0, 0.0, 0.0, 0.0, 0.0, 0.0]) + 0.05 * rng.standard_normal(6)
        out.append(Observation(k * dt_s, _Q.copy(), np.zeros(6), T, wrench, k))
    return out


def _median_us(samples_ns: list[int]) -> float:
    return statistics.median(samples_ns) / 1e3


@bench.command("safety")
def bench_safety(
    ticks: int = typer.Option(20_000, min=1000, help="Control ticks to time."),
    dt_s: float = typer.Option(1e-3, help="Control period [s]."),
) -> None:
    """Median cost of SafetyMonitor.check (all rules quiet) and of CommandFilter.apply (free and limited)."""
    config = SafetyConfig()
    monitor = SafetyMonitor(config)
    observations = _observations(ticks, dt_s)
    check_ns = []
    for obs in observations:
        monitor.heartbeat(obs.time_s)
        t0 = time.perf_counter_ns()
        decision = monitor.check(obs)
        check_ns.append(time.perf_counter_ns() - t0)
        if not decision.may_move:
            raise typer.Exit(code=1)  # the benchmark's scan must stay quiet; a stop here is a bug

    rng = np.random.default_rng(1)
    J = rng.normal(scale=0.3, size=(3, 6))
    limits = FilterLimits.from_safety(config, near_patient=True, ddq_max_rad_s2=(4.0,) * 6, dq_max_rad_s=(1.5,) * 6)
    filt = CommandFilter(limits, dt_s)
    p = np.array([0.6, 0.0, 0.6])
    dq = np.linalg.pinv(J) @ np.array([0.0, 0.0, 0.009])  # sweeping at 9 mm/s, under the 10 mm/s cap
    free_ns, limited_ns = [], []
    for _ in range(min(ticks, 5000)):
        small, big = 0.01 * rng.standard_normal(6), 100.0 * rng.standard_normal(6)
        t0 = time.perf_counter_ns()
        filt.apply(_Q, dq, small, J, p)
        t1 = time.perf_counter_ns()
        out = filt.apply(_Q, dq, big, J, p)
        t2 = time.perf_counter_ns()
        free_ns.append(t1 - t0)
        if out.scale < 1.0:
            limited_ns.append(t2 - t1)
    typer.echo(
        json.dumps(
            {
                "ticks": ticks,
                "check_median_us": round(_median_us(check_ns), 2),
                "check_p99_us": round(float(np.percentile(check_ns, 99)) / 1e3, 2),
                "filter_unlimited_median_us": round(_median_us(free_ns), 2),
                "filter_limited_median_us": round(_median_us(limited_ns), 2) if limited_ns else None,
            },
            indent=2,
        )
    )
