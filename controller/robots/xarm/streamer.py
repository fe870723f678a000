"""Fill the servo stream between control ticks, so the box gets a fresh target every one of its servo cycles.

In servo mode the xArm executes each ``set_servo_angle_j`` target at once, at full speed, and then holds
(UFACTORY: "send high frequency, small step commands"). A control tick that sends one target per 8–10 ms into a
box cycling at 250 Hz makes the arm move in bursts: the joint velocity jumps between ~0 and 2–3 times the
commanded one, and the probe's inertia on the F/T sensor reads 1–2.4 N in free air (measured through the double,
docs/xarm.md), which the safety monitor rightly counts as contact, so the approach ran under the 10 mm/s
near-patient cap and was stopped at 15 mm/s.

``ServoStreamer`` runs a thread that, between ticks, sends the last target moved on along its commanded velocity
(q + q̇ (t − t_target)), at most ``horizon_s`` ahead: if the control loop stalls, the arm stops advancing instead
of running on. The thread never changes what the controller decided; each tick's target replaces the stream's.
A failed call stops the stream and is handed to the next tick (``failure``), which maps its code as for any call.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.robots.xarm.sdk import XArmSdk
from controller.types import FloatArray

API_OK = (0, 2)


@dataclass(frozen=True)
class StreamStats:
    sent: int  # targets the thread sent between ticks
    skipped: int  # periods when a tick's own target was recent enough


class ServoStreamer:
    def __init__(
        self, sdk: XArmSdk, rate_hz: float, horizon_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._sdk, self.period_s, self.horizon_s, self._clock = sdk, 1.0 / rate_hz, horizon_s, clock
        self._lock = threading.Lock()
        self._q: FloatArray | None = None
        self._dq = np.zeros(0)
        self._t_target = 0.0
        self._t_sent = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.failure: int | None = None  # the SDK code of the call that stopped the stream
        self._sent = self._skipped = 0

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self.failure = None
        self._thread = threading.Thread(target=self._run, name="xarm-servo-stream", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=1.0)
        with self._lock:
            self._q = None

    def send(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> int:
        """Send a tick's target now (the SDK's code back); the stream carries it on at ``dq_rad_s`` until the next.
        Under the stream's lock, so an older extrapolation cannot overtake it."""
        with self._lock:
            code = int(self._sdk.set_servo_angle_j(np.asarray(q_rad, dtype=float).tolist(), is_radian=True))
            now = self._clock()
            if code in API_OK:
                self._q, self._dq = np.asarray(q_rad, dtype=float).copy(), np.asarray(dq_rad_s, dtype=float).copy()
                self._t_target = self._t_sent = now
            else:
                self._q = None
            return code

    def hold(self) -> None:
        """Send nothing more until the next tick's target (teach mode, a fault, a disconnect)."""
        with self._lock:
            self._q = None

    @property
    def stats(self) -> StreamStats:
        return StreamStats(self._sent, self._skipped)

    def _run(self) -> None:
        next_t = self._clock()
        while not self._stop.is_set():
            next_t += self.period_s
            delay = next_t - self._clock()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = self._clock()  # late: carry on from now, do not send a burst to catch up
            self._send_due()

    def _send_due(self) -> None:
        with self._lock:
            if self._q is None or self.failure is not None:
                return
            now = self._clock()
            if now - self._t_sent < 0.5 * self.period_s:
                self._skipped += 1  # a tick's target went out moments ago
                return
            ahead = min(now - self._t_target, self.horizon_s)
            target = self._q + self._dq * ahead
            code = self._sdk.set_servo_angle_j(target.tolist(), is_radian=True)
            self._t_sent = now
            if code in API_OK:
                self._sent += 1
            else:
                self.failure, self._q = int(code), None
