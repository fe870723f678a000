"""The worker link's close never waits for a peer that stopped reading.

A frozen backend (SIGSTOP) reads nothing: the worker's sender thread blocks in ``sendall`` once the socket buffer is
full. The worker had stopped the robot, written its result, and then hung in ``Link.close`` for as long as the
backend stayed frozen (close waited for the send lock the blocked sender held), holding its robot's lease."""

from __future__ import annotations

import socket
import threading
import time

from controller.worker.link import Link, LinkClosed
from controller.worker.protocol import EVENTS, Error


def test_close_returns_at_once_while_a_send_is_blocked_on_a_peer_that_does_not_read() -> None:
    ours, frozen_peer = socket.socketpair()
    link = Link(ours, EVENTS)
    sent = [0]
    outcome: list[BaseException] = []

    def flood() -> None:
        try:
            while True:
                link.send(Error("test", "x" * 4096))
                sent[0] += 1
        except LinkClosed as e:
            outcome.append(e)

    sender = threading.Thread(target=flood, daemon=True)
    sender.start()
    last, steady_since = -1, time.monotonic()
    while time.monotonic() - steady_since < 0.3:  # the count stops rising: the sender is blocked in sendall
        if sent[0] != last:
            last, steady_since = sent[0], time.monotonic()
        time.sleep(0.01)
    assert sender.is_alive() and sent[0] > 0

    closer = threading.Thread(target=link.close, daemon=True)
    closer.start()
    closer.join(5.0)
    assert not closer.is_alive(), "close blocked behind the sender"
    sender.join(5.0)
    assert not sender.is_alive() and isinstance(outcome[0], LinkClosed)
    frozen_peer.close()
