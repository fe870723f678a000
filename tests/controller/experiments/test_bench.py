"""The controller benchmark times what it says: as many ticks as asked, on both paths, with a sane ratio."""

from __future__ import annotations

from controller.experiments.bench import bench_controller


def test_bench_controller_times_the_asked_ticks_on_every_path() -> None:
    ticks: list[int] = []
    result = bench_controller(min_ticks=300, on_tick=lambda: ticks.append(1))

    assert result["ticks"] == result["replay_ticks"] == result["paper_path_ticks"] == result["task_path_ticks"] == 300
    assert len(ticks) == 1200
    assert 0.0 < float(result["tick_replay_median_us"]) < float(result["paper_path_tick_median_us"])  # type: ignore[arg-type]
    assert 0.0 < float(result["tick_median_us"]) <= float(result["tick_p99_us"])  # type: ignore[arg-type]
    assert float(result["speedup"]) > 1.0  # type: ignore[arg-type]
    assert float(result["compiled_outer_loop_speedup"]) > 0.0  # type: ignore[arg-type]
    assert 0.0 < float(result["outer_loop_call_median_us"]) < float(result["tick_replay_median_us"])  # type: ignore[arg-type]
