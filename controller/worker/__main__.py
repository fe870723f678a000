"""``python -m controller.worker --fd N``: a control worker speaking the worker protocol on socket fd N."""

from __future__ import annotations

import argparse
import logging
import signal
import sys

from controller.worker.jobs import make_job
from controller.worker.link import Link
from controller.worker.protocol import COMMANDS
from controller.worker.shell import WorkerShell


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controller.worker", description=__doc__)
    parser.add_argument("--fd", type=int, required=True, help="inherited file descriptor of a connected socket")
    parser.add_argument("--start-timeout-s", type=float, default=30.0)
    parser.add_argument("--pulse-fd", type=int, default=None, help="socket on which the backend's pulse beats")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s worker %(levelname)s %(message)s")
    # Ctrl-C in the backend's terminal must not cut the robot off mid-contact: the backend (or, if it is gone,
    # the heartbeat watchdog) asks for a controlled stop instead.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pulse = Link.from_fd(args.pulse_fd, COMMANDS) if args.pulse_fd is not None else None
    shell = WorkerShell(Link.from_fd(args.fd, COMMANDS), make_job, start_timeout_s=args.start_timeout_s, pulse=pulse)
    return shell.run()


if __name__ == "__main__":
    sys.exit(main())
