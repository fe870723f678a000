"""A message link over a connected stream socket: thread-safe ``send``, line-by-line ``receive``."""

from __future__ import annotations

import contextlib
import select
import socket
import threading
from collections.abc import Iterator

from controller.worker.protocol import MAX_LINE_BYTES, Message, ProtocolError, decode, encode


class LinkClosed(ProtocolError):
    """The other end closed the link (or the process behind it died)."""


class Link:
    """One end of the worker link. ``send`` may be called from any thread; ``receive`` from one reader thread."""

    def __init__(self, sock: socket.socket, registry: dict[str, type[Message]]) -> None:
        self._sock = sock
        self._registry = registry
        self._send_lock = threading.Lock()
        self._close_lock = threading.Lock()
        self._closed = False

    @classmethod
    def from_fd(cls, fd: int, registry: dict[str, type[Message]]) -> Link:
        return cls(socket.socket(fileno=fd), registry)

    def send(self, message: Message) -> None:
        data = encode(message)
        with self._send_lock:
            if self._closed:
                raise LinkClosed("worker link is closed")
            try:
                self._sock.sendall(data)
            except OSError as e:
                raise LinkClosed(f"worker link: send failed ({e})") from e

    def receive(self) -> Iterator[Message]:
        """Messages as they arrive; ends when the other side closes. A malformed line raises ``ProtocolError``."""
        buffer = bytearray()
        while True:
            newline = buffer.find(b"\n")
            if newline >= 0:
                line = bytes(buffer[:newline])
                del buffer[: newline + 1]
                if line.strip():
                    yield decode(line, self._registry)
                continue
            if len(buffer) > MAX_LINE_BYTES:
                raise ProtocolError(f"worker link: a line exceeds {MAX_LINE_BYTES} bytes")
            try:
                chunk = self._sock.recv(65536)
            except OSError:
                chunk = b""
            if not chunk:
                return
            buffer += chunk

    def has_pending_input(self) -> bool:
        """Whether bytes (or the end of the stream) wait to be read: the other side has spoken."""
        if self._closed:
            return False
        try:
            readable, _, _ = select.select([self._sock], [], [], 0.0)
        except (OSError, ValueError):
            return False
        return bool(readable)

    def close(self) -> None:
        """Close at once, even while another thread is blocked in ``send`` to a peer that stopped reading (a frozen
        backend): the shutdown wakes that sender with an error, so the send lock is taken only after it."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        with self._send_lock:
            self._sock.close()
