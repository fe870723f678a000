"""A spawned helper (``controller.child_process``) ends when the process it serves is killed: a worker killed with
SIGKILL runs no clean-up, and its renderer and detector, blocked on their request queues, stayed alive for good."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from cli.processes import read_process

ROOT = Path(__file__).resolve().parents[2]


def test_a_child_ends_within_seconds_of_its_parent_being_killed() -> None:
    parent = subprocess.Popen(
        [sys.executable, "-m", "tests.controller.child_process_parent"], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    child = None
    try:
        assert parent.stdout is not None
        child = read_process(int(parent.stdout.readline()))
        assert child is not None and child.ppid == parent.pid
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 5.0
        while (now := read_process(child.pid)) is not None and now.key == child.key:
            assert time.monotonic() < deadline, f"child {child.pid} outlived its killed parent by 5 s"
            time.sleep(0.05)
    finally:
        parent.kill()
        parent.wait(10)
        if child is not None and (left := read_process(child.pid)) is not None and left.key == child.key:
            os.kill(child.pid, signal.SIGKILL)  # do not leave what the test failed on running
