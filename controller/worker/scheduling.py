"""The paced control loop's CPU priority: Linux's real-time class, where the system permits it.

Why not ``nice``: a Linux desktop puts every session in a scheduling group of its own (autogroup), and groups
share the CPU equally whatever their processes' nice values, so a nice value only orders processes inside the
backend's own session. Measured with ``sonospine bench loop`` on this 2-core machine among other sessions'
work: the board job's 1 kHz loop missed ~36 % of its deadlines in the normal class, at nice 0 or -10 alike, and
0.2 % in ``SCHED_FIFO`` (tick start lateness p99 8.5 ms → 0.2 ms).

So while a paced loop runs, every thread of the worker is put in ``SCHED_FIFO`` at a low priority (the loop
shares the GIL with the worker's reader, outbox and beat threads: one of them preempted in the normal class
while holding the GIL would hold the loop up with it). ``SCHED_RESET_ON_FORK`` makes whatever the worker starts
(the imaging child, the renderer, threads made during the loop) begin in the normal class, below the loop. The
kernel's real-time throttling (95 % of each second by default) keeps a runaway loop from locking a core. After
the loop — the imaging of a scan's frames is long, heavy and not time-critical — the threads go back to the
normal class.

Without the privilege (``CAP_SYS_NICE`` or an ``rtprio`` limit; root in a container, or
``/etc/security/limits.d``), nothing changes and the reason is logged and reported in the loop's statistics.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

log = logging.getLogger(__name__)

MAX_RT_PRIORITY = 49  # above the kernel's own threaded interrupt handlers (50) would be wrong for a user program


@dataclass(frozen=True)
class LoopScheduling:
    """What the loop ran under: ``rt_priority`` > 0 in SCHED_FIFO, 0 in the normal class (with ``note`` saying why)."""

    rt_priority: int
    note: str


def _thread_ids() -> list[int]:
    return [int(tid) for tid in os.listdir("/proc/self/task")]


def _set_all(policy: int, priority: int) -> None:
    param = os.sched_param(priority)
    for tid in _thread_ids():
        try:
            os.sched_setscheduler(tid, policy, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue


def enter_realtime(rt_priority: int) -> LoopScheduling:
    """Put the worker's threads in SCHED_FIFO at ``rt_priority`` (1–49); 0 leaves them in the normal class."""
    if not 0 <= rt_priority <= MAX_RT_PRIORITY:
        raise ValueError(f"rt_priority={rt_priority}; allowed 0 (normal class) or 1–{MAX_RT_PRIORITY}")
    if rt_priority == 0:
        return LoopScheduling(0, "normal class (real-time priority off)")
    if not hasattr(os, "SCHED_FIFO") or not os.path.isdir("/proc/self/task"):
        return LoopScheduling(0, "normal class (no real-time scheduling on this system)")
    try:
        _set_all(os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, rt_priority)
    except PermissionError as e:
        leave_realtime()  # undo any thread already moved
        note = f"normal class: the real-time class was not permitted ({e.strerror}); give the worker CAP_SYS_NICE"
        log.warning("control loop in the %s", note)
        return LoopScheduling(0, note)
    return LoopScheduling(rt_priority, f"SCHED_FIFO priority {rt_priority}")


def leave_realtime() -> None:
    """Every thread of the worker back to the normal class (dropping a privilege is always permitted)."""
    if hasattr(os, "SCHED_OTHER") and os.path.isdir("/proc/self/task"):
        _set_all(os.SCHED_OTHER, 0)
