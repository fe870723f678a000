"""The robot's own controller stops it, or its connection drops, in the middle of a sweep: no lift-off can be sent,
so the scan ends ABORTED at once with the reason as a stop record, and what it recorded is kept (issue 12, "faults
through the double": each ends the scan aborted with the reason and its data kept)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from controller.errors import XArmConnectionLost, XArmFaulted
from controller.faults.robot import FaultyRobot
from controller.robots.base import Action, Observation
from controller.scan.plan import ScanPlan
from tests.controller.sim_parts import run_scan, sim_parts


class FailingRobot(FaultyRobot):
    """The sim robot, until the test arms ``failure``: then the call it names raises it, as XArmRobot does."""

    def __init__(self, inner: Any) -> None:
        super().__init__(inner)
        self.failure: tuple[str, Exception] | None = None
        self.raised = False
        self.calls_after_raising = 0

    def _maybe_fail(self, call: str) -> None:
        self.calls_after_raising += self.raised
        if self.failure is not None and self.failure[0] == call:
            self.raised = True
            raise self.failure[1]

    def get_observation(self) -> Observation:
        self._maybe_fail("get_observation")
        return super().get_observation()

    def send_action(self, action: Action) -> Action:
        self._maybe_fail("send_action")
        return super().send_action(action)

    def disconnect(self) -> None:
        if self.failure is not None and isinstance(self.failure[1], XArmConnectionLost):
            self.inner.disconnect()
            raise XArmConnectionLost("not connected")  # the driver's own disconnect cannot reach the box either
        super().disconnect()


FAILURES = {
    "connection lost": ("get_observation", XArmConnectionLost("lost the xArm at double://127.0.0.1:18333: timeout")),
    "emergency stop": ("send_action", XArmFaulted("xArm faulted: command refused: code 2 (emergency stop)")),
}


@pytest.mark.parametrize("name", list(FAILURES))
def test_a_robot_that_fails_mid_sweep_ends_the_scan_aborted_with_its_data(phantom_dir: Path, name: str) -> None:
    call, error = FAILURES[name]
    parts = sim_parts(phantom_dir)
    robot = FailingRobot(parts.robot)
    armed_at: dict[str, float] = {}

    def fail_in_the_sweep(job: Any, tick: Any) -> None:
        if robot.failure is None and tick.state == "sweep" and job.record.frames >= 3:
            robot.failure = (call, error)
            armed_at["t"] = tick.time_s

    run = run_scan(
        ScanPlan(target_force_n=9.0, imaging="inline", sweep_limit_mm=30.0),
        replace(parts, robot=robot),
        on_tick=fail_in_the_sweep,
    )
    result, last = run.result, run.ticks[-1]
    assert "t" in armed_at, "the sweep never started"
    assert result["state"] == "aborted" and last.done and last.state == "aborted"
    assert type(error).__name__ in result["stop_reason"] and str(error) in result["stop_reason"]
    # at once: the failing tick is the last; nothing else is sent to the robot (no lift-off, no retract)
    assert robot.raised and robot.calls_after_raising == 0
    assert result["transitions"][-1]["target"] == "aborted"
    stops = [e for e in result["safety_events"] if e["verdict"] == "stop"]
    assert [e["rule"] for e in stops] == ["robot_fault"]
    assert [(e.kind, e.data["verdict"]) for e in last.safety_events] == [("robot_fault", "stop")]
    # the data recorded before the failure is kept
    assert result["frames"] >= 3 and result["force"]["rms_error_n"] is not None
