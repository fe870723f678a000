"""How much of the planned sweep a scan's result rests on: the whole, a part, or nothing (and why).

A scan stopped or aborted after its sweep began (a Stop pressed, a safety stop, the backend gone silent) still
has the frames it recorded; the imaging runs on them and the result is **partial**: the report says what share
of the planned sweep was swept and which of the marked levels the swept stretch reached. Those levels are an
estimate from the marks — the region's levels spaced evenly between the start mark (S's origin, the caudal
level) and the end mark — because the imaging names levels only by counting every planned spinous process,
which a part of the sweep cannot do. When nothing could be measured, the record says why.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from controller.scan.report import CompletenessRecord

LEVELS_METHOD = (
    "estimated from the marks: the region's levels spaced evenly from the start mark (caudal) to the end mark"
)


def levels_reached(levels_cranial_first: Sequence[str], region_length_mm: float, reached_y_mm: float) -> list[str]:
    """The marked levels at or below ``reached_y_mm`` along S's y (start mark at 0, end mark at the region's
    length), cranial first like ``levels_cranial_first``."""
    n = len(levels_cranial_first)
    if n == 0 or not math.isfinite(reached_y_mm):
        return []
    caudal_first = list(reversed(levels_cranial_first))
    pitch_mm = region_length_mm / (n - 1) if n > 1 else 0.0
    reached = [name for k, name in enumerate(caudal_first) if k * pitch_mm <= reached_y_mm + 1e-6]
    return list(reversed(reached))


def completeness(
    *,
    state: str,
    stop_reason: str | None,
    sweep_start_y_mm: float,
    sweep_end_y_mm: float,
    reached_y_mm: float,
    levels_cranial_first: Sequence[str],
    region_length_mm: float,
    no_result: str | None,
) -> CompletenessRecord:
    """The record for a scan that ended in ``state`` (``done`` or ``aborted``); ``no_result``: why the imaging
    made nothing (None when it measured)."""
    planned_mm = sweep_end_y_mm - sweep_start_y_mm
    if planned_mm <= 0:
        raise ValueError(f"sweep_end_y_mm ({sweep_end_y_mm}) must be beyond sweep_start_y_mm ({sweep_start_y_mm})")
    began = math.isfinite(reached_y_mm)
    finished = state == "done"
    end_mm = sweep_end_y_mm if finished else reached_y_mm if began else sweep_start_y_mm
    swept_mm = min(max(end_mm - sweep_start_y_mm, 0.0), planned_mm)
    share = swept_mm / planned_mm
    if not began:
        no_result = no_result or "the sweep had not begun"
    if no_result is not None:
        status, reason = "none", no_result
        if not finished and stop_reason:
            reason = f"{no_result} (the scan stopped: {stop_reason})"
    elif finished:
        status, reason = "complete", None
    else:
        status = "partial"
        reason = f"the scan stopped after {swept_mm:.0f} of {planned_mm:.0f} mm: {stop_reason or 'stopped'}"
    return CompletenessRecord(
        status=status,
        reason=reason,
        planned_mm=round(planned_mm, 1),
        swept_mm=round(swept_mm, 1),
        share=round(share, 3),
        levels_planned=list(levels_cranial_first),
        levels_swept=levels_reached(levels_cranial_first, region_length_mm, sweep_end_y_mm if finished else end_mm),
        levels_method=LEVELS_METHOD,
    )
