"""Fan-out of live telemetry from worker threads to WebSocket clients on the event loop.

Publishing never blocks the worker link's reader: each subscriber has a small queue that drops its oldest
message when a client is slow. The last message per scan is kept so a client that connects mid-scan sees the
current state at once.
"""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass, field
from typing import Any

END = "end"


@dataclass(eq=False)
class Subscription:
    scan_id: int
    queue: asyncio.Queue[dict[str, Any]] = field(default_factory=lambda: asyncio.Queue(maxsize=256))
    dropped: int = 0


class TelemetryHub:
    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lock = threading.Lock()
        self._subscriptions: dict[int, set[Subscription]] = {}
        self._last: dict[int, dict[str, Any]] = {}
        self._ended: dict[int, dict[str, Any]] = {}

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def subscribe(self, scan_id: int) -> Subscription:
        sub = Subscription(scan_id)
        with self._lock:
            self._subscriptions.setdefault(scan_id, set()).add(sub)
            for message in (self._last.get(scan_id), self._ended.get(scan_id)):
                if message is not None:
                    sub.queue.put_nowait(message)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            subs = self._subscriptions.get(sub.scan_id)
            if subs is not None:
                subs.discard(sub)
                if not subs:
                    del self._subscriptions[sub.scan_id]

    def publish(self, scan_id: int, message: dict[str, Any]) -> None:
        """Thread-safe; never waits."""
        with self._lock:
            self._last[scan_id] = message
            subs = list(self._subscriptions.get(scan_id, ()))
        self._deliver(subs, message)

    def end(self, scan_id: int, state: str, reason: str | None) -> None:
        """The scan is over: tell subscribers (they close), forget its last sample."""
        message = {"type": END, "scan_id": scan_id, "state": state, "reason": reason}
        with self._lock:
            self._last.pop(scan_id, None)
            self._ended[scan_id] = message
            if len(self._ended) > 1000:
                self._ended.pop(next(iter(self._ended)))
            subs = list(self._subscriptions.get(scan_id, ()))
        self._deliver(subs, message)

    def reset(self, scan_id: int) -> None:
        with self._lock:
            self._ended.pop(scan_id, None)
            self._last.pop(scan_id, None)

    def _deliver(self, subs: list[Subscription], message: dict[str, Any]) -> None:
        loop = self._loop
        if not subs or loop is None or loop.is_closed():
            return
        for sub in subs:
            loop.call_soon_threadsafe(_put_dropping_oldest, sub, message)


def _put_dropping_oldest(sub: Subscription, message: dict[str, Any]) -> None:
    if sub.queue.full():
        sub.queue.get_nowait()
        sub.dropped += 1
    sub.queue.put_nowait(message)
