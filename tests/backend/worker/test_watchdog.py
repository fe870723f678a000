"""The worker's backend-silence watchdog, on a hand-driven clock."""

from __future__ import annotations

from controller.worker.watchdog import BackendWatchdog


class Clock:
    def __init__(self) -> None:
        self.now = 64.0

    def __call__(self) -> float:
        return self.now


def test_expires_only_after_the_timeout() -> None:
    clock = Clock()
    watchdog = BackendWatchdog(0.25, clock)  # binary-exact numbers: the boundary is tested exactly
    clock.now += 0.25
    assert not watchdog.expired()  # exactly the limit is still within it
    clock.now += 2**-20
    assert watchdog.expired() and watchdog.silent_for_s() == 0.25 + 2**-20


def test_any_message_resets_it() -> None:
    clock = Clock()
    watchdog = BackendWatchdog(0.2, clock)
    for _ in range(10):
        clock.now += 0.15
        watchdog.heard()
        assert not watchdog.expired()


def test_a_closed_link_expires_at_once() -> None:
    watchdog = BackendWatchdog(0.2, Clock())
    watchdog.link_closed()
    assert watchdog.expired()
