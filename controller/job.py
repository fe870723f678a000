"""What the worker runs: a ``ControlJob``, one control tick per ``step()``.

The worker shell (``controller.worker.shell``) owns the process, the link, heartbeats, pacing, telemetry and
artifact recording; a job owns the robot and the control law. Jobs: the board experiment, the full scan, and a
test-only job (``controller.worker.jobs``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Frame:
    """One ultrasound frame with where and how hard it was taken; appended to the scan's frames file."""

    time_s: float
    image: npt.NDArray[np.uint8]  # (H, W) grey levels
    T_world_probe: npt.NDArray[np.float64]  # (4, 4)
    wrench_world: npt.NDArray[np.float64]  # (6,) [N, N·m]
    detection: dict[str, float] | None = None  # e.g. {"lateral_mm": ..., "confidence": ...}


@dataclass(frozen=True)
class JobSafetyEvent:
    kind: str
    message: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class JobTick:
    """What one control tick produced. ``values`` holds extra job-specific numbers (units in their names)."""

    time_s: float
    state: str
    done: bool = False
    force_n: float | None = None  # measured pressing force [N]
    target_force_n: float | None = None  # [N]
    T_world_probe: npt.NDArray[np.float64] | None = None  # (4, 4)
    p_world_probe_m: npt.NDArray[np.float64] | None = None  # (3,), when only the position is known
    values: dict[str, float] = field(default_factory=dict)
    frame: Frame | None = None
    safety_events: tuple[JobSafetyEvent, ...] = ()


class ControlJob(Protocol):
    """A control procedure the worker can run. ``step`` must not block longer than about one ``dt_s``."""

    @property
    def dt_s(self) -> float:
        """[s] control period."""

    def start(self) -> None:
        """Connect and get ready; called once, before the first ``step``."""

    def step(self) -> JobTick:
        """Run one control tick."""

    def request_stop(self, reason: str) -> None:
        """Controlled stop: end the motion, lift off, retract, then report ``done``. Never restarts by itself."""

    def result(self) -> dict[str, Any]:
        """The job's report (metrics, measurements) once ``done``; JSON-serialisable."""
