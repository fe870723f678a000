"""CPU load for benchmarks: Debian's ``stress-ng`` (``make stress-ng`` installs it) with K CPU hogs.

The hogs run in a session of their own, at the caller's priority, and the whole group is killed at the end (a
kill of stress-ng's parent alone can leave its hogs running)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager


class LoadUnavailable(RuntimeError):
    pass


@contextmanager
def cpu_load(hogs: int) -> Iterator[int | None]:
    """Yield the load's process group id (None for ``hogs == 0``: no load)."""
    if hogs < 0:
        raise ValueError(f"cpu hogs = {hogs}; allowed: 0 (no load) or more")
    if hogs == 0:
        yield None
        return
    stress_ng = shutil.which("stress-ng")
    if stress_ng is None:
        raise LoadUnavailable("stress-ng is not installed (make stress-ng installs it from Debian)")
    process = subprocess.Popen(
        [stress_ng, "--cpu", str(hogs), "--timeout", "0", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        yield process.pid
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(10)
