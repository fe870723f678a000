"""The worker's side of the heartbeat: the backend must be heard from at least every ``timeout_s``."""

from __future__ import annotations

import time
from collections.abc import Callable


class BackendWatchdog:
    """Tracks the time since the last message from the backend (any message counts as a heartbeat).

    ``expired()`` becomes true at the first check more than ``timeout_s`` after the last message, or as soon as
    the link is known to be closed; the worker then stops its job by itself.
    """

    def __init__(self, timeout_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_s = timeout_s
        self._clock = clock
        self._last_heard = clock()
        self._closed = False

    def heard(self) -> None:
        self._last_heard = self._clock()

    def link_closed(self) -> None:
        self._closed = True

    @property
    def closed(self) -> bool:
        return self._closed

    def silent_for_s(self) -> float:
        return self._clock() - self._last_heard

    def expired(self) -> bool:
        return self._closed or self.silent_for_s() > self.timeout_s
