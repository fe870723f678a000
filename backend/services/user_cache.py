"""Signed-in accounts, remembered for a moment so that a request does not need a database round trip (and a
thread-pool hop) just to learn who is asking.

An entry lives ``ttl_s`` (2 s). Changes made through this server (``PATCH /users/{id}``) drop the entry at once;
a change made directly in the database (``sonospine users …``, another process) takes effect within ``ttl_s``.
Entries are detached ORM objects with every column loaded: read them, never add them to a session.
"""

from __future__ import annotations

import threading
import time

from backend.db.tables import User


class UserCache:
    def __init__(self, ttl_s: float = 2.0) -> None:
        self.ttl_s = ttl_s
        self._lock = threading.Lock()
        self._entries: dict[int, tuple[float, User]] = {}

    def get(self, user_id: int) -> User | None:
        with self._lock:
            entry = self._entries.get(user_id)
        if entry is None or time.monotonic() - entry[0] > self.ttl_s:
            return None
        return entry[1]

    def put(self, user: User) -> None:
        with self._lock:
            if len(self._entries) > 10_000:
                self._entries.clear()
            self._entries[user.id] = (time.monotonic(), user)

    def invalidate(self, user_id: int | None = None) -> None:
        with self._lock:
            if user_id is None:
                self._entries.clear()
            else:
                self._entries.pop(user_id, None)
