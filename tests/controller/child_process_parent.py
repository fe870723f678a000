"""``python -m tests.controller.child_process_parent``: a parent that starts a ``ChildProcess`` which waits for
requests forever, prints the child's pid, and waits to be killed (tests/controller/test_child_process.py)."""

from __future__ import annotations

import sys
import time
from typing import Any

from controller.child_process import ChildProcess
from controller.errors import ControllerError


def serve_forever(requests: Any, results: Any) -> None:
    results.put(("ready", None))
    while requests.get() is not None:  # as the renderer and the detector do: blocked on the next request
        pass


def main() -> None:
    child = ChildProcess(serve_forever, (), "test child")
    child.start()
    while not child.ready(ControllerError):
        time.sleep(0.05)
    print(child._process.pid, flush=True)
    time.sleep(600)


if __name__ == "__main__":
    sys.exit(main())
