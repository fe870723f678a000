"""WebSocket tickets: a short-lived, single-use word that opens one WebSocket, so no token is put in a URL.

Browsers cannot send an ``Authorization`` header when they open a WebSocket, and a token in the URL ends up in
access logs, proxies and browser history. Instead the page asks ``POST /api/v1/auth/ws-ticket`` (with its bearer
token) for a ticket and opens ``wss://…?ticket=…``. A ticket is random, valid for ``ws_ticket_ttl_s`` (30 s),
works once, and carries the claims of the token it was issued for: the session or client behind it is checked
again when the socket opens, so a ticket outlives neither a logout nor a deactivation. (Access logs redact
``ticket=`` values too; see ``backend.api.middleware``.)

In memory: a ticket is used by the same server process that issued it (one process serves the console).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from backend.errors import Unauthorized
from backend.security import TokenClaims, new_secret, secret_digest


@dataclass(frozen=True)
class Ticket:
    ticket: str
    expires_in_s: int


class TicketBook:
    MAX_OPEN = 10_000  # a signed-in client asking for tickets in a loop must not grow this without bound

    def __init__(self, ttl_s: int) -> None:
        self.ttl_s = ttl_s
        self._lock = threading.Lock()
        self._open: dict[str, tuple[float, TokenClaims]] = {}

    def issue(self, claims: TokenClaims) -> Ticket:
        ticket = new_secret()
        now = time.monotonic()
        with self._lock:
            if len(self._open) >= self.MAX_OPEN:
                self._open = {k: v for k, v in self._open.items() if v[0] > now}
            if len(self._open) >= self.MAX_OPEN:
                self._open.pop(next(iter(self._open)))  # the oldest still-open ticket
            self._open[secret_digest(ticket)] = (now + self.ttl_s, claims)
        return Ticket(ticket, self.ttl_s)

    def redeem(self, ticket: str) -> TokenClaims:
        """The claims a ticket was issued for; it cannot be used again. ``Unauthorized`` if unknown or expired."""
        with self._lock:
            entry = self._open.pop(secret_digest(ticket), None)
        if entry is None:
            raise Unauthorized("the WebSocket ticket is not valid or was already used; get a new one")
        expires_at, claims = entry
        if expires_at < time.monotonic():
            raise Unauthorized(f"the WebSocket ticket expired (tickets last {self.ttl_s} s); get a new one")
        return claims
