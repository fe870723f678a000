"""What share of the planned sweep a result rests on, and which marked levels the swept stretch reached."""

from __future__ import annotations

import math

import pytest

from controller.scan.completeness import completeness, levels_reached

LEVELS = ("T10", "T11", "T12", "L1", "L2", "L3")  # cranial first; L3 at the start mark (y 0), T10 at the end (250 mm)


def _record(state: str, reached_y_mm: float, no_result: str | None = None, stop_reason: str | None = "stop pressed"):
    return completeness(
        state=state,
        stop_reason=stop_reason,
        sweep_start_y_mm=-15.0,
        sweep_end_y_mm=265.0,
        reached_y_mm=reached_y_mm,
        levels_cranial_first=LEVELS,
        region_length_mm=250.0,
        no_result=no_result,
    )


def test_levels_are_reached_from_the_start_mark_up() -> None:
    assert levels_reached(LEVELS, 250.0, -5.0) == []
    assert levels_reached(LEVELS, 250.0, 0.0) == ["L3"]
    assert levels_reached(LEVELS, 250.0, 120.0) == ["L1", "L2", "L3"]  # pitch 50 mm: L1 at 100, T12 at 150
    assert levels_reached(LEVELS, 250.0, 250.0) == list(LEVELS)
    assert levels_reached(LEVELS, 250.0, math.nan) == []


def test_a_stopped_sweep_that_was_measured_is_partial_with_its_share_and_reason() -> None:
    c = _record("aborted", 125.0)
    assert c.status == "partial" and c.planned_mm == 280.0 and c.swept_mm == 140.0 and c.share == 0.5
    assert c.levels_swept == ["L1", "L2", "L3"] and c.levels_planned == list(LEVELS)
    assert c.reason == "the scan stopped after 140 of 280 mm: stop pressed"


def test_a_finished_sweep_is_complete_and_a_failed_imaging_is_no_result_with_why() -> None:
    done = _record("done", 262.0, stop_reason=None)
    assert done.status == "complete" and done.share == 1.0 and done.reason is None and done.levels_swept == list(LEVELS)
    failed = _record("aborted", 10.0, no_result="ImagingError: too short")
    assert failed.status == "none" and failed.reason == "ImagingError: too short (the scan stopped: stop pressed)"
    assert 0.0 < failed.share < 1.0


def test_a_stop_before_the_sweep_is_no_result_and_a_bad_sweep_is_refused() -> None:
    before = _record("aborted", math.nan)
    assert before.status == "none" and before.share == 0.0 and before.levels_swept == []
    assert before.reason == "the sweep had not begun (the scan stopped: stop pressed)"
    with pytest.raises(ValueError, match=r"sweep_end_y_mm \(-20.0\) must be beyond sweep_start_y_mm \(-15.0\)"):
        completeness(
            state="done", stop_reason=None, sweep_start_y_mm=-15.0, sweep_end_y_mm=-20.0, reached_y_mm=0.0,
            levels_cranial_first=LEVELS, region_length_mm=250.0, no_result=None,
        )  # fmt: skip
