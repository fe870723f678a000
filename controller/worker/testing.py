"""``HoldJob``: a test-only control job that holds the probe still; no robot, no physics.

It exists so the worker shell and the backend's supervision (heartbeats, stop, crash, artifacts) can be tested
quickly and deterministically. It is not a fake of any real job: it reports its own fixed pose and its target
as the force, says so in its result, and never runs for a real scan unless a setting names it.

Fault knobs for tests: ``fail_at_tick`` raises inside ``step``; ``hang_at_tick`` blocks ``step`` for an hour
(the backend must notice the silent worker and kill it); ``self_stop_at_tick`` stops the job by itself, as a
safety rule of a real job would, and its result says ``aborted`` with the reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.errors import ConfigError
from controller.job import Frame, JobTick

_ALLOWED = {
    "ticks",
    "dt_s",
    "target_force_n",
    "frame_every",
    "retract_ticks",
    "fail_at_tick",
    "hang_at_tick",
    "tick_wait_s",
    "self_stop_at_tick",
    "gains_file",
    "region",
}


@dataclass
class HoldJob:
    ticks: int = 100
    dt_s: float = 0.01
    target_force_n: float = 5.0
    frame_every: int = 0  # write a small frame every N ticks (0: none)
    retract_ticks: int = 5
    fail_at_tick: int | None = None
    hang_at_tick: int | None = None
    tick_wait_s: float = 0.0  # each tick waits this long (as a simulated scan waits for its renderer on a busy machine)
    self_stop_at_tick: int | None = None
    gains_file: str | None = None  # not used; reported back so tests can check what a scan's plan hands a job
    region: dict[str, Any] | None = None  # the marked region: not used, reported back like gains_file

    def __post_init__(self) -> None:
        if self.ticks < 1 or not 1e-4 <= self.dt_s <= 1.0:
            raise ConfigError(f"hold job: ticks={self.ticks} must be ≥ 1 and dt_s={self.dt_s} within 1e-4–1 s")
        self._tick = 0
        self._retract_left = self.retract_ticks
        self._stop_reason: str | None = None
        self._self_stopped = False
        self._state = "idle"
        self._T = np.eye(4)
        self._T[:3, 3] = (0.6, 0.0, 0.45)

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> HoldJob:
        # The backend's, and the sim table's patient (the console's depth image comes from it): not used here.
        unknown = set(params) - _ALLOWED - {"robot", "scan_id", "artifact_dir", "phantom_dir"}
        if unknown:
            raise ConfigError(f"hold job: unknown parameter(s) {sorted(unknown)}; allowed: {sorted(_ALLOWED)}")
        return cls(**{k: v for k, v in params.items() if k in _ALLOWED})

    def start(self) -> None:
        self._state = "hold"

    def request_stop(self, reason: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = reason

    def step(self) -> JobTick:
        self._tick += 1
        if self.fail_at_tick is not None and self._tick >= self.fail_at_tick:
            raise RuntimeError(f"hold job: injected failure at tick {self._tick}")
        if self.hang_at_tick is not None and self._tick >= self.hang_at_tick:
            time.sleep(3600.0)
        if self.tick_wait_s > 0:
            time.sleep(self.tick_wait_s)
        if self.self_stop_at_tick is not None and self._tick == self.self_stop_at_tick and self._stop_reason is None:
            self._stop_reason, self._self_stopped = f"safety: injected stop at tick {self._tick}", True
        if self._state == "hold" and (self._stop_reason is not None or self._tick >= self.ticks):
            self._state = "retract"
        elif self._state == "retract":
            self._retract_left -= 1
            if self._retract_left <= 0:
                self._state = "done"
        time_s = self._tick * self.dt_s
        in_contact = self._state == "hold"
        frame = None
        if self.frame_every and self._tick % self.frame_every == 0:
            frame = Frame(
                time_s=time_s,
                image=np.full((8, 8), self._tick % 256, dtype=np.uint8),
                T_world_probe=self._T.copy(),
                wrench_world=np.zeros(6),
            )
        return JobTick(
            time_s=time_s,
            state=self._state,
            done=self._state == "done",
            force_n=self.target_force_n if in_contact else 0.0,
            target_force_n=self.target_force_n if in_contact else 0.0,
            T_world_probe=self._T,
            values={"tick": float(self._tick)},
            frame=frame,
        )

    def result(self) -> dict[str, Any]:
        return {
            "schema": "sonospine.holdjob/1",
            "test_job": True,
            "ticks": self._tick,
            "state": "aborted" if self._self_stopped else self._state,
            "stopped": self._stop_reason is not None,
            "stop_reason": self._stop_reason,
            "target_force_n": self.target_force_n,
            "gains_file": self.gains_file,
            "region": self.region,
        }
