"""The double's wire format and what a client makes of a peer that does not speak it."""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Iterator

import pytest

from controller.errors import XArmConnectFailed, XArmDoubleError
from controller.robots import XArmConfig
from controller.robots.xarm import XArmRobot
from controller.robots.xarm.double import wire


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    a, b = socket.socketpair()
    yield a, b
    a.close()
    b.close()


def test_messages_round_trip_and_split_reads(pair: tuple[socket.socket, socket.socket]) -> None:
    a, b = pair
    message = {"id": 3, "call": "set_servo_angle_j", "args": [[0.1, -0.2, 0.3, 0.0, 0.5, 1e-9]], "kwargs": {}}
    data = wire.encode(message) + wire.encode({"report": {"state": 1}})
    for i in range(0, len(data), 5):  # in pieces, as TCP may deliver them
        a.sendall(data[i : i + 5])
    assert wire.receive(b) == message
    assert wire.receive(b) == {"report": {"state": 1}}
    a.close()
    assert wire.receive(b) is None  # the peer closed


@pytest.mark.parametrize(
    ("raw", "why"),
    [
        (struct.pack(">I", wire.MAX_MESSAGE_BYTES + 1), "announces"),
        (struct.pack(">I", 4) + b"\xff\xfe{}", "not UTF-8 JSON"),
        (struct.pack(">I", 3) + b"[1]", "JSON list"),
    ],
)
def test_what_is_not_the_wire_is_refused(pair: tuple[socket.socket, socket.socket], raw: bytes, why: str) -> None:
    a, b = pair
    a.sendall(raw)
    with pytest.raises(XArmDoubleError, match=why):
        wire.receive(b)


def test_a_port_that_is_not_a_double_fails_the_connect() -> None:
    """Something listens but sends no report (here: an HTTP-ish banner): refused before the arm is touched."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]

    def serve() -> None:
        sock, _ = listener.accept()
        sock.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
        sock.recv(100)
        sock.close()

    threading.Thread(target=serve, daemon=True).start()
    arm = XArmRobot(XArmConfig(address=f"double://127.0.0.1:{port}"))
    with pytest.raises(XArmConnectFailed, match="not an xArm double"):
        arm.connect()
    listener.close()
