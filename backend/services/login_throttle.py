"""Sign-in throttling, decided before any password is hashed: per source address and per account name.

- **Per source**: at most ``login_attempts_per_source`` attempts per ``source_window_s`` from one address,
  counted when they arrive (so a burst of parallel attempts is cut off at once, before it reaches the hasher).
- **Per account name**: after ``login_failures_per_account`` failures within ``account_window_s`` the name is
  throttled until the oldest failure leaves the window. Names that have no account are throttled the same way, so
  the answers do not tell which names exist. A successful sign-in clears its name's failures.

Both are moving windows (``limits``' in-memory storage): the ``Retry-After`` a refusal carries is when the next
attempt would be admitted. The lasting consequence of many failures, the lockout, is in the database
(``backend.services.users``); these windows are in memory and start empty when the server restarts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

from limits import RateLimitItemPerSecond
from limits.storage import MemoryStorage
from limits.strategies import MovingWindowRateLimiter

from backend.settings import AuthSettings


@dataclass(frozen=True)
class Refusal:
    """Why a sign-in attempt is not admitted, and in how many seconds one would be."""

    kind: Literal["source", "account"]
    retry_after_s: int
    first: bool  # the first refusal of this block: worth an audit entry (the later ones repeat it)

    def message(self, limit: int, window_s: int) -> str:
        who = "from this address" if self.kind == "source" else "for this user name"
        what = "sign-in attempts" if self.kind == "source" else "failed sign-ins"
        return f"too many {what} {who} (at most {limit} per {window_s} s); try again in {self.retry_after_s} s"


class LoginThrottle:
    def __init__(self, settings: AuthSettings) -> None:
        self.settings = settings
        self._limiter = MovingWindowRateLimiter(MemoryStorage())
        self._per_source = RateLimitItemPerSecond(settings.login_attempts_per_source, settings.source_window_s)
        self._per_account = RateLimitItemPerSecond(settings.login_failures_per_account, settings.account_window_s)
        self._blocked: set[tuple[str, str]] = set()  # blocks already reported (for ``Refusal.first``)

    @staticmethod
    def _name(username: str) -> str:
        return username.casefold()[:64]

    def admit(self, source: str, username: str) -> Refusal | None:
        """Count an attempt from ``source``; a ``Refusal`` when it must be turned away before any hashing."""
        name = self._name(username)
        if not self._limiter.test(self._per_account, "account", name):
            return self._refusal("account", name, self._per_account)
        if not self._limiter.hit(self._per_source, "source", source):
            return self._refusal("source", source, self._per_source)
        self._blocked.discard(("source", source))
        self._blocked.discard(("account", name))
        return None

    def failed(self, username: str) -> None:
        self._limiter.hit(self._per_account, "account", self._name(username))

    def succeeded(self, username: str) -> None:
        self._limiter.clear(self._per_account, "account", self._name(username))

    def clear_account(self, username: str) -> None:
        """An administrator unlocked the account: its name's window starts empty too."""
        self.succeeded(username)
        self._blocked.discard(("account", self._name(username)))

    def _refusal(self, kind: Literal["source", "account"], key: str, item: RateLimitItemPerSecond) -> Refusal:
        stats = self._limiter.get_window_stats(item, kind, key)
        retry_after_s = max(1, math.ceil(stats.reset_time - time.time()))
        first = (kind, key) not in self._blocked
        if len(self._blocked) > 100_000:  # bounded: a flood from many addresses must not grow it without end
            self._blocked.clear()
        self._blocked.add((kind, key))
        return Refusal(kind=kind, retry_after_s=retry_after_s, first=first)
