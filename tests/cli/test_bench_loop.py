"""``sonospine bench loop``'s measurement: a real worker's board run, its loop statistics read back."""

from __future__ import annotations

from cli.bench_loop import run_phase


def test_a_phase_reports_the_loops_own_deadline_statistics() -> None:
    phase = run_phase(seconds=2.0, rt_priority=0)
    assert phase["ended"] == "done", phase
    assert phase["ticks"] > 1000  # the board job ticks at 1 kHz for 2 s (and its lift-off)
    assert 0 <= phase["overruns"] <= phase["deadline_misses"] <= phase["ticks"]
    assert 0 <= phase["late_median_us"] <= phase["late_p99_us"] <= phase["late_max_us"]
    assert phase["step_median_us"] > 0 and phase["rt_priority"] == 0
