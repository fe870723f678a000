"""The paced loop's real-time class (controller.worker.scheduling): entered for every thread, left after the loop,
never inherited by what the worker starts, and refused cleanly where the system does not permit it."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from controller.worker import scheduling
from controller.worker.scheduling import enter_realtime, leave_realtime


def _policy(tid: int) -> int:
    return os.sched_getscheduler(tid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)


def _fifo_permitted() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (PermissionError, AttributeError):
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="Linux scheduling classes")


def test_every_thread_enters_the_real_time_class_and_leaves_it_and_children_start_normal() -> None:
    if not _fifo_permitted():
        pytest.skip("this system does not permit SCHED_FIFO (no CAP_SYS_NICE / rtprio limit)")
    parked = threading.Event()
    other = threading.Thread(target=parked.wait, daemon=True)
    other.start()
    try:
        got = enter_realtime(5)
        assert got.rt_priority == 5 and "SCHED_FIFO" in got.note
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        assert len(tids) >= 2 and all(_policy(t) == os.SCHED_FIFO for t in tids)
        child = subprocess.run(
            [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"], capture_output=True, text=True
        )
        assert int(child.stdout) == os.SCHED_OTHER  # reset on fork: the imaging child runs below the loop
    finally:
        leave_realtime()
        parked.set()
        other.join(5)
    assert _policy(0) == os.SCHED_OTHER


def test_a_system_that_refuses_the_real_time_class_leaves_everything_as_it_was(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[tuple[int, int]] = []

    def refuse(tid: int, policy: int, param: os.sched_param) -> None:
        calls.append((tid, policy))
        if policy != os.SCHED_OTHER:
            raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(scheduling.os, "sched_setscheduler", refuse)
    got = enter_realtime(10)
    assert got.rt_priority == 0 and "not permitted" in got.note and "CAP_SYS_NICE" in got.note
    assert calls[-1][1] == os.SCHED_OTHER  # undone


def test_zero_is_the_normal_class_and_out_of_range_priorities_are_refused() -> None:
    assert enter_realtime(0).rt_priority == 0
    with pytest.raises(ValueError, match="rt_priority=50"):
        enter_realtime(50)


def test_the_backend_asks_the_real_time_class_for_hardware_robots_only() -> None:
    from backend.services.scans import RunPlan
    from backend.services.supervisor import _drives_hardware

    def plan(robot: object) -> RunPlan:
        return RunPlan(scan_id=1, robot_id=1, job="scan", params={"robot": robot} if robot is not None else {})

    assert _drives_hardware(plan({"kind": "xarm", "address": "192.168.1.10"}))
    assert not _drives_hardware(plan({"kind": "sim"}))
    assert not _drives_hardware(plan(None))  # test jobs without a robot record
