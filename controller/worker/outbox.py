"""Events to the backend, sent from their own thread so the control loop never waits for the link.

Control events (state, safety, heartbeat, error, done) are queued in order and never dropped. Telemetry goes
through a small drop-oldest buffer: if the link is slower than the loop, the newest samples win and the count
of dropped ones travels with the next sample.
"""

from __future__ import annotations

import collections
import logging
import threading

import numpy as np
from scipy.spatial.transform import Rotation

from controller.worker.job import JobTick
from controller.worker.link import Link, LinkClosed
from controller.worker.protocol import Message, Telemetry

log = logging.getLogger(__name__)


def telemetry_message(tick: JobTick, seq: int, dropped: int) -> Telemetry:
    p = q = None
    if tick.T_world_probe is not None:
        T = np.asarray(tick.T_world_probe, dtype=float)
        p = T[:3, 3].tolist()
        q = Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True).tolist()
    elif tick.p_world_probe_m is not None:
        p = np.asarray(tick.p_world_probe_m, dtype=float).tolist()
    return Telemetry(
        seq=seq,
        time_s=tick.time_s,
        state=tick.state,
        force_n=tick.force_n,
        target_force_n=tick.target_force_n,
        p_world_probe_m=p,
        q_world_probe_wxyz=q,
        values=dict(tick.values),
        dropped=dropped,
    )


class Outbox:
    def __init__(self, link: Link, telemetry_capacity: int = 32) -> None:
        self._link = link
        self._events: collections.deque[Message] = collections.deque()
        self._telemetry: collections.deque[JobTick] = collections.deque(maxlen=telemetry_capacity)
        self._wake = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="worker-outbox", daemon=True)
        self.offered = 0
        self.sent = 0
        self.link_alive = True

    @property
    def dropped(self) -> int:
        return self.offered - self.sent - len(self._telemetry)

    def start(self) -> None:
        self._thread.start()

    def put_event(self, message: Message) -> None:
        with self._wake:
            self._events.append(message)
            self._wake.notify()

    def offer_telemetry(self, tick: JobTick) -> None:
        """Never blocks: a full buffer drops its oldest sample."""
        with self._wake:
            self._telemetry.append(tick)
            self.offered += 1
            self._wake.notify()

    def close(self, timeout_s: float = 5.0) -> None:
        """Send what is queued (events first), then stop the sender thread."""
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join(timeout_s)

    def _next(self) -> Message | None:
        with self._wake:
            while not (self._events or self._telemetry or self._closing):
                self._wake.wait()
            if self._events:
                return self._events.popleft()
            if not self._telemetry:
                return None  # closing and drained
            tick = self._telemetry.popleft()
            self.sent += 1
            seq, dropped = self.sent, self.dropped
        return telemetry_message(tick, seq, dropped)  # outside the lock: the loop may offer meanwhile

    def _run(self) -> None:
        while True:
            message = self._next()
            if message is None:
                return
            if not self.link_alive:
                continue  # keep draining so the loop's buffers stay bounded
            try:
                self._link.send(message)
            except LinkClosed as e:
                log.warning("worker link closed while sending %s: %s", message.TYPE, e)
                self.link_alive = False
