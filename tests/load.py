"""Load the tests make for themselves: a busy machine is what a scan meets on a hospital PC or a lab laptop.

``cpu_load`` runs Debian's ``stress-ng`` (installed by ``make test``) with more CPU hogs than this machine has
cores, at the tests' own priority, for as long as the block runs; ``request_flood`` keeps some threads reading
the API as a busy console would. Timing-sensitive tests run their flow inside both and assert the same outcomes
as on a quiet machine.
"""

from __future__ import annotations

import shutil
import subprocess
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest

DEFAULT_HOGS = 4  # twice the cores of the machines this runs on


@contextmanager
def cpu_load(hogs: int = DEFAULT_HOGS) -> Iterator[None]:
    stress_ng = shutil.which("stress-ng")
    if stress_ng is None:
        pytest.skip("stress-ng is not installed (make test installs it from Debian)")
    process = subprocess.Popen(
        [stress_ng, "--cpu", str(hogs), "--timeout", "600s", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        yield
    finally:
        process.kill()
        process.wait(10)


@contextmanager
def request_flood(request: Callable[[], int], threads: int = 4) -> Iterator[dict[int, int]]:
    """``threads`` threads calling ``request`` (returning an HTTP status) back to back; yields the status counts."""
    stop = threading.Event()
    counts: dict[int, int] = {}
    lock = threading.Lock()

    def loop() -> None:
        while not stop.is_set():
            status = request()
            with lock:
                counts[status] = counts.get(status, 0) + 1

    workers = [threading.Thread(target=loop, daemon=True) for _ in range(threads)]
    for worker in workers:
        worker.start()
    try:
        yield counts
    finally:
        stop.set()
        for worker in workers:
            worker.join(30)
