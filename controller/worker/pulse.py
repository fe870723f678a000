"""``python -m controller.worker.pulse``: the worker's heartbeat, from a small process that does nothing else.

The worker stops its job when it has not heard from the backend for 200 ms (``Start.backend_silence_s``). Sent
from a thread of the backend, that heartbeat shared the backend's GIL with every request it serves: on a busy
machine a request thread that held the GIL while the OS had it off the CPU delayed a beat past 200 ms, and a
scan that was going well was stopped (measured: 204 ms with four CPU hogs and a console reading the scan list).

So the beat comes from this process, one per worker, which shares no interpreter with anything. It tells the
backend's liveness apart from its punctuality:

- The backend writes a byte on a pipe every beat; the pulse does not need it to be on time, only to keep coming.
  A backend that stalls (starved, a long collection) for up to ``patience_s`` keeps the worker's beat going.
- A backend that **dies** closes the pipe (the kernel does, whatever killed it): the pulse exits at once and
  the worker sees its pulse socket close, which is a stop at the next tick (faster than 200 ms of silence).
- A backend **frozen** longer than ``patience_s`` (SIGSTOP, a deadlock) counts as dead: the beats stop, and the
  worker stops 200 ms later. The pulse also ends as soon as the worker is gone (its socket reads end-of-file),
  also while it holds its beats back for a frozen backend: it never outlives its worker.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import socket
import sys
import time
from collections.abc import Callable

from controller.worker.protocol import Heartbeat, encode

EXIT_BACKEND_GONE = 0
EXIT_WORKER_GONE = 0
PULSE_NICE = -5  # above the API's threads and the browser, where the OS permits (root, CAP_SYS_NICE)


def run(
    worker: socket.socket,
    backend_fd: int,
    period_s: float,
    patience_s: float,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Beat to ``worker`` every ``period_s`` while the backend's pipe ``backend_fd`` has spoken within
    ``patience_s``; return when the backend closes it or the worker stops listening."""
    last_alive = clock()
    next_beat = last_alive
    seq = 0
    while True:
        readable, _, _ = select.select([backend_fd, worker.fileno()], [], [], max(0.0, next_beat - clock()))
        if worker.fileno() in readable and not _still_there(worker):
            return EXIT_WORKER_GONE  # noticed even while the beats are held back for a frozen backend
        if backend_fd in readable:
            try:
                data = os.read(backend_fd, 4096)
            except OSError:
                data = b""
            if not data:
                return EXIT_BACKEND_GONE
            last_alive = clock()
        now = clock()
        if now < next_beat:
            continue
        next_beat = max(next_beat + period_s, now)  # after a stall of this process: beat now, no burst
        if now - last_alive > patience_s:
            continue  # the backend is frozen: let the worker's 200 ms run out
        seq += 1
        try:
            worker.sendall(encode(Heartbeat(seq)))
        except OSError:
            return EXIT_WORKER_GONE


def _still_there(worker: socket.socket) -> bool:
    """The worker sends nothing on this socket: readable means it has closed its end (or died)."""
    try:
        return bool(worker.recv(4096))
    except BlockingIOError:
        return True
    except OSError:
        return False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controller.worker.pulse", description=__doc__)
    parser.add_argument("--worker-fd", type=int, required=True, help="connected socket to the worker")
    parser.add_argument("--backend-fd", type=int, required=True, help="read end of the backend's liveness pipe")
    parser.add_argument("--period-s", type=float, required=True)
    parser.add_argument("--patience-s", type=float, required=True)
    args = parser.parse_args(argv)
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, PULSE_NICE)
    worker = socket.socket(fileno=args.worker_fd)
    try:
        return run(worker, args.backend_fd, args.period_s, args.patience_s)
    finally:
        with contextlib.suppress(OSError):
            worker.shutdown(socket.SHUT_RDWR)
        worker.close()


if __name__ == "__main__":
    sys.exit(main())
