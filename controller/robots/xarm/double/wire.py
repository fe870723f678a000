"""The double's wire format: each message a 4-byte big-endian length, then that many bytes of UTF-8 JSON.

Three kinds of message (all JSON objects):

- request (client → box): ``{"id": n, "call": "set_servo_angle_j", "args": [...], "kwargs": {...}}``
- reply (box → client): ``{"id": n, "result": ...}`` or ``{"id": n, "error": "why"}`` (a call the box does not know)
- report (box → client, pushed at the report rate): ``{"report": {"mode": 1, "state": 1, ...}}``, what the SDK's
  report thread fills its properties from.
"""

from __future__ import annotations

import json
import socket
import struct
from typing import Any

from controller.errors import XArmDoubleError

MAX_MESSAGE_BYTES = 1 << 20  # a report or a reply is < 2 kB; anything near this is not ours
_LENGTH = struct.Struct(">I")


def encode(message: dict[str, Any]) -> bytes:
    body = json.dumps(message, separators=(",", ":")).encode()
    if len(body) > MAX_MESSAGE_BYTES:
        raise XArmDoubleError(f"message of {len(body)} bytes; the wire allows at most {MAX_MESSAGE_BYTES}")
    return _LENGTH.pack(len(body)) + body


def _recv_exactly(sock: socket.socket, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        chunk = sock.recv(n - got)
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def receive(sock: socket.socket) -> dict[str, Any] | None:
    """The next message, or None when the peer closed the connection. Raises on a message that is not ours."""
    head = _recv_exactly(sock, _LENGTH.size)
    if head is None:
        return None
    (length,) = _LENGTH.unpack(head)
    if length > MAX_MESSAGE_BYTES:
        raise XArmDoubleError(
            f"a message announces {length} bytes (at most {MAX_MESSAGE_BYTES}): "
            "the peer does not speak the double's wire"
        )
    body = _recv_exactly(sock, length)
    if body is None:
        return None
    try:
        message = json.loads(body)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise XArmDoubleError(f"a message of {length} bytes is not UTF-8 JSON: {exc}") from exc
    if not isinstance(message, dict):
        raise XArmDoubleError(f"a message is a JSON {type(message).__name__}; the wire carries objects")
    return message
