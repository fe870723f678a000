"""A worker process on the far end of a socket pair, for a bench or a test that plays the backend itself.

The backend's supervisor (``backend.services.worker_process``) starts workers its own way: with their pulse
process, a log file and a session of their own. This is the bare process — ``python -m controller.worker`` on
an inherited socket — and the backend's end of the link, with a thread collecting every event it sends.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
from dataclasses import dataclass

from controller.worker.link import Link
from controller.worker.protocol import EVENTS, Message


@dataclass(frozen=True)
class SpawnedWorker:
    process: subprocess.Popen[bytes]
    link: Link  # the backend's end: send commands on it
    events: list[Message]  # what the worker has sent, in order (appended live by ``reader``)
    reader: threading.Thread

    def close(self, timeout_s: float = 10.0) -> None:
        """Wait for the reader to see the link end, then close the backend's end."""
        self.reader.join(timeout_s)
        self.link.close()


def spawn_worker() -> SpawnedWorker:
    backend_sock, worker_sock = socket.socketpair()
    try:
        process = subprocess.Popen(
            [sys.executable, "-m", "controller.worker", "--fd", str(worker_sock.fileno())],
            pass_fds=[worker_sock.fileno()],
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        backend_sock.close()
        raise
    finally:
        worker_sock.close()  # the child holds its own copy
    link = Link(backend_sock, EVENTS)
    events: list[Message] = []
    reader = threading.Thread(target=lambda: events.extend(link.receive()), daemon=True)
    reader.start()
    return SpawnedWorker(process, link, events, reader)
