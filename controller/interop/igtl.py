"""OpenIGTLink transport: ``IgtlReceiver`` (a client that keeps every message) and ``IgtlServer`` (streams to any
number of clients without ever blocking the caller). The wire format is ``pyigtl``'s codec (``MessageBase`` packs,
parses the header, unpacks the body); the sockets are ours, because ``pyigtl``'s own client and server do not fit a
control loop:

- its client keeps only the latest message per device, so frames that arrive between two polls vanish without a
  count, and after the server closes the connection its thread spins on the dead socket at full CPU;
- its server installs SIGTERM/SIGINT handlers (a worker process has its own, and ``signal.signal`` fails off the
  main thread), serves one client at a time, and ``send_message(wait=True)`` waits forever while nobody listens.

Timestamps on the wire are seconds since 1970 (UTC), as PLUS Server sends them.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import pyigtl

from controller.errors import InteropError

HEADER_SIZE = pyigtl.MessageBase.IGTL_HEADER_SIZE  # 58 bytes
MAX_BODY_BYTES = 256 * 1024 * 1024  # a larger body is not an OpenIGTLink stream (or not one we can hold)


@dataclass(frozen=True)
class Received:
    """One message as it came off the wire. ``message`` is None when its body could not be decoded (``error``
    says why); ``received_wall_s`` is this host's ``time.time()`` when its last byte arrived."""

    message_type: str
    device_name: str
    timestamp_s: float  # the sender's stamp [s since 1970]
    received_wall_s: float
    message: pyigtl.MessageBase | None
    error: str | None = None


class _Stopped(Exception):
    """The receiver was closed while waiting for bytes."""


class _NotOpenIgtLink(InteropError):
    """What the peer sends does not parse as OpenIGTLink headers."""


class IgtlReceiver:
    """An OpenIGTLink client on its own thread: connects (and reconnects) to ``host:port`` and queues every message
    it receives, up to ``queue_size`` (older ones are then dropped and counted in ``overflowed``)."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        queue_size: int = 64,
        reconnect_s: float = 0.2,
        stall_timeout_s: float = 5.0,
    ) -> None:
        self.host, self.port = host, port
        self.reconnect_s, self.stall_timeout_s = reconnect_s, stall_timeout_s
        self._queue: deque[Received] = deque()
        self._queue_size = queue_size
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.connected = False
        self.connections = 0  # how many times a connection was made
        self.overflowed = 0
        self.last_error: str | None = None
        self.protocol_error: str | None = None  # the latest "this is not an OpenIGTLink stream"

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"igtl-client {self.host}:{self.port}", daemon=True)
            self._thread.start()

    def drain(self) -> list[Received]:
        """Every message received since the last call, oldest first."""
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        return items

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.connected = False

    # --- the thread ------------------------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                sock = socket.create_connection((self.host, self.port), timeout=1.0)
            except OSError as error:
                self.last_error = f"cannot connect to {self.host}:{self.port}: {error}"
                self._stop.wait(self.reconnect_s)
                continue
            self.connected, self.connections = True, self.connections + 1
            try:
                sock.settimeout(0.1)  # so a close is noticed within 0.1 s
                while not self._stop.is_set():
                    self._push(self._read_message(sock))
            except _Stopped:
                pass
            except _NotOpenIgtLink as error:
                self.last_error = self.protocol_error = f"{self.host}:{self.port}: {error}"
            except (OSError, InteropError) as error:
                self.last_error = f"{self.host}:{self.port}: {error}"
            finally:
                self.connected = False
                sock.close()
            self._stop.wait(self.reconnect_s)

    def _push(self, item: Received) -> None:
        with self._lock:
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self.overflowed += 1
            self._queue.append(item)

    def _read_message(self, sock: socket.socket) -> Received:
        header = self._read_exact(sock, HEADER_SIZE, idle_ok=True)
        try:
            fields = pyigtl.MessageBase.parse_header(header)
        except (UnicodeDecodeError, ValueError) as bad:
            raise _NotOpenIgtLink(f"not an OpenIGTLink header ({bad}); is this port an OpenIGTLink server?") from bad
        body_size = int(fields["body_size"])
        if fields["header_version"] not in (1, 2) or body_size > MAX_BODY_BYTES:
            raise _NotOpenIgtLink(
                f"not an OpenIGTLink header (version {fields['header_version']}, body {body_size} bytes; "
                f"allowed: version 1 or 2, at most {MAX_BODY_BYTES} bytes)"
            )
        body = self._read_exact(sock, body_size, idle_ok=False)
        received_wall_s = time.time()
        message_type, device = str(fields["message_type"]), str(fields["device_name"])
        message = pyigtl.MessageBase.create_message(message_type)
        problem: str | None = None
        if message is None:
            problem = f"message type {message_type!r} is not one pyigtl decodes"
        else:
            try:
                message.unpack(fields, body)
            except Exception as failure:  # pyigtl raises anything from struct.error to NotImplementedError
                message, problem = (
                    None,
                    f"{message_type} body could not be decoded: {type(failure).__name__}: {failure}",
                )
        return Received(message_type, device, float(fields["timestamp"]), received_wall_s, message, problem)

    def _read_exact(self, sock: socket.socket, size: int, *, idle_ok: bool) -> bytes:
        """``size`` bytes; between messages (``idle_ok``) waiting is silence, not an error; inside one, a stream
        that stalls for ``stall_timeout_s`` is broken."""
        chunks, got = [], 0
        last_progress = time.monotonic()
        while got < size:
            if self._stop.is_set():
                raise _Stopped
            try:
                chunk = sock.recv(min(size - got, 1 << 20))
            except TimeoutError:
                if not (idle_ok and got == 0) and time.monotonic() - last_progress > self.stall_timeout_s:
                    raise InteropError(f"a message stalled for {self.stall_timeout_s:g} s mid-way") from None
                continue
            if not chunk:
                raise InteropError("the server closed the connection")
            chunks.append(chunk)
            got += len(chunk)
            last_progress = time.monotonic()
        return b"".join(chunks)


class _Client:
    """One connected client of an ``IgtlServer``: its own queue and sending thread, so a slow client only loses its
    own oldest messages."""

    def __init__(self, sock: socket.socket, queue_size: int, on_close: object) -> None:
        self.sock = sock
        self.queue: deque[pyigtl.MessageBase] = deque()
        self.queue_size = queue_size
        self.dropped = 0
        self.wake = threading.Condition()
        self.closed = False
        self._on_close = on_close
        self.thread = threading.Thread(target=self._run, name="igtl-server client", daemon=True)
        self.thread.start()

    def put(self, message: pyigtl.MessageBase) -> None:
        with self.wake:
            if len(self.queue) >= self.queue_size:
                self.queue.popleft()
                self.dropped += 1
            self.queue.append(message)
            self.wake.notify()

    def close(self) -> None:
        with self.wake:
            self.closed = True
            self.wake.notify()

    def _run(self) -> None:
        try:
            while True:
                with self.wake:
                    while not self.queue and not self.closed:
                        self.wake.wait(0.5)
                    if self.closed:
                        return
                    message = self.queue.popleft()
                self.sock.sendall(message.pack())
        except OSError:
            pass  # the client went away; the server forgets it
        finally:
            self.closed = True
            self.sock.close()
            self._on_close(self)  # type: ignore[operator]


class IgtlServer:
    """An OpenIGTLink server on ``host:port`` (port 0: any free one; ``port`` then says which). ``send`` never
    blocks: each client has a queue of ``queue_size`` messages, and a client that falls behind loses its oldest.
    ``sticky`` messages (e.g. the scan's state) are also sent to clients that connect later."""

    def __init__(self, host: str, port: int, *, queue_size: int = 32) -> None:
        self.host = host
        self.queue_size = queue_size
        self._clients: list[_Client] = []
        self._sticky: dict[str, pyigtl.MessageBase] = {}
        self._lock = threading.Lock()
        self._dropped_closed = 0
        try:
            self._listener = socket.create_server((host, port), reuse_port=False)
        except OSError as error:
            raise InteropError(f"cannot listen on {host}:{port} for OpenIGTLink: {error}") from error
        self._listener.settimeout(0.2)
        self.port: int = self._listener.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, name=f"igtl-server :{self.port}", daemon=True)
        self._thread.start()

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    @property
    def dropped(self) -> int:
        """Messages a slow client never got (its queue was full)."""
        with self._lock:
            return self._dropped_closed + sum(c.dropped for c in self._clients)

    def send(self, message: pyigtl.MessageBase, *, sticky: bool = False) -> None:
        with self._lock:
            if sticky:
                self._sticky[message.device_name] = message
            clients = list(self._clients)
        for client in clients:
            client.put(message)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._listener.close()
        with self._lock:
            clients = list(self._clients)
        for client in clients:
            client.close()
            client.thread.join(timeout=5.0)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                sock, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(2.0)  # a client that stops reading is dropped, not waited for
            with self._lock:
                client = _Client(sock, self.queue_size, self._forget)
                self._clients.append(client)
                sticky = list(self._sticky.values())
            for message in sticky:
                client.put(message)

    def _forget(self, client: _Client) -> None:
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
                self._dropped_closed += client.dropped
