"""Events to the backend, sent from their own thread so the control loop never waits for the link.

Control events (state, safety, heartbeat, error, done) are queued in order and never dropped. Telemetry goes
through a small drop-oldest buffer: if the link is slower than the loop, the newest samples win and the count
of dropped ones travels with the next sample. Ultrasound frames for the live view keep only the newest one,
at most ``live_frame_hz``, and are JPEG-encoded here, on the sender thread, never in the loop.
"""

from __future__ import annotations

import base64
import collections
import io
import logging
import threading

import numpy as np
from scipy.spatial.transform import Rotation

from controller.job import Frame, JobTick
from controller.worker.link import Link, LinkClosed
from controller.worker.protocol import LiveFrame, Message, Telemetry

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


LIVE_FRAME_MAX_WIDTH_PX = 640
LIVE_FRAME_JPEG_QUALITY = 80


def live_frame_message(frame: Frame) -> LiveFrame:
    """The frame as a JPEG preview (at most ``LIVE_FRAME_MAX_WIDTH_PX`` wide) with its pose and detection."""
    from PIL import Image

    image = Image.fromarray(np.ascontiguousarray(frame.image, dtype=np.uint8))
    scale = min(1.0, LIVE_FRAME_MAX_WIDTH_PX / image.width)
    if scale < 1.0:
        image = image.resize((round(image.width * scale), round(image.height * scale)), Image.Resampling.BILINEAR)
    buffer = io.BytesIO()
    image.save(buffer, format="JPEG", quality=LIVE_FRAME_JPEG_QUALITY)
    return LiveFrame(
        time_s=frame.time_s,
        media_type="image/jpeg",
        data_b64=base64.b64encode(buffer.getvalue()).decode("ascii"),
        width=image.width,
        height=image.height,
        scale=scale,
        T_world_probe=np.asarray(frame.T_world_probe, dtype=float).tolist(),
        detection=dict(frame.detection) if frame.detection is not None else None,
    )


class Outbox:
    def __init__(self, link: Link, telemetry_capacity: int = 32, live_frame_hz: float = 10.0) -> None:
        self._link = link
        self._events: collections.deque[Message] = collections.deque()
        self._telemetry: collections.deque[JobTick] = collections.deque(maxlen=telemetry_capacity)
        self._frame: Frame | None = None  # the newest frame not yet sent; an older one is simply replaced
        self._frame_period_s = 1.0 / live_frame_hz
        self._last_frame_time_s = -float("inf")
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

    def offer_frame(self, frame: Frame) -> None:
        """Never blocks: keeps the newest frame for the live view, at most one per ``1 / live_frame_hz`` of job time."""
        if frame.time_s - self._last_frame_time_s < self._frame_period_s - 1e-9:
            return
        with self._wake:
            self._last_frame_time_s = frame.time_s
            self._frame = frame
            self._wake.notify()

    def close(self, timeout_s: float = 5.0) -> None:
        """Send what is queued (events first), then stop the sender thread."""
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join(timeout_s)

    def _next(self) -> Message | None:
        with self._wake:
            while not (self._events or self._telemetry or self._frame is not None or self._closing):
                self._wake.wait()
            if self._events:
                return self._events.popleft()
            frame, self._frame = self._frame, None
            if frame is None:
                if not self._telemetry:
                    return None  # closing and drained
                tick = self._telemetry.popleft()
                self.sent += 1
                seq, dropped = self.sent, self.dropped
        # Encoding outside the lock: the loop may offer meanwhile.
        if frame is not None:
            try:
                return live_frame_message(frame)
            except Exception:  # a preview must never take the link down
                log.exception("live frame at %.3f s could not be encoded; skipped", frame.time_s)
                return self._next()
        return telemetry_message(tick, seq, dropped)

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
