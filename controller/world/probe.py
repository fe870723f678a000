"""The simulated ultrasound scanner: B-mode images of the phantom where the probe really is, as an
``UltrasoundSource`` on the simulated clock.

At each frame time the scanner takes the probe's true pose and contact force from the physics (``SimWorld``),
expresses the pose in the patient's body where it is at that instant (breathing moves it, ``T_world_patient_at``),
renders the image (``models.ultrasound``, in a child process or inline) and delivers it ``scanner_latency_s``
later, stamped ``image_lag_s`` late (the lag the probe's temporal calibration must find). The image's truth (where
the spinous process really is in it) rides along for scoring.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.child_process import ChildProcess
from controller.errors import UltrasoundSourceError
from controller.sensing.ultrasound import FrameTruth, SourceClock, SourceStats, UltrasoundImage
from controller.types import FloatArray
from controller.world.sim_world import SimWorld


@dataclass(frozen=True)
class RenderRequest:
    seq: int
    time_s: float  # when the image is taken (world clock)
    T_patient_probe: FloatArray  # (4, 4) [m], the true pose in the phantom's frame
    force_n: float


@dataclass(frozen=True)
class Rendered:
    seq: int
    pixels: np.ndarray  # (480, 640) uint8
    truth: FrameTruth
    render_ms: float


class Renderer:
    """The phantom's simulated probe (lives in whichever process renders)."""

    def __init__(self, phantom_dir: Path, render_scale: float) -> None:
        from models.phantom import load_phantom
        from models.ultrasound import UltrasoundConfig, UltrasoundSimulator

        self.simulator = UltrasoundSimulator(
            load_phantom(Path(phantom_dir)), UltrasoundConfig(render_scale=render_scale)
        )

    def render(self, request: RenderRequest) -> Rendered:
        t0 = time.perf_counter()
        frame = self.simulator.render(request.T_patient_probe, request.force_n)
        truth = frame.spinous if frame.sp_in_view else None
        return Rendered(
            seq=request.seq,
            pixels=frame.image,
            truth=FrameTruth(
                lateral_mm=None if truth is None else float(truth.lateral_mm),
                level=None if truth is None else truth.level,
            ),
            render_ms=(time.perf_counter() - t0) * 1e3,
        )


def _render_process(phantom_dir: str, render_scale: float, requests: Any, results: Any) -> None:
    try:
        renderer = Renderer(Path(phantom_dir), render_scale)
        results.put(("ready", None))
    except Exception as error:  # reported to the parent, which refuses to start the scan
        results.put(("error", f"{type(error).__name__}: {error}"))
        return
    while True:
        request = requests.get()
        if request is None:
            return
        try:
            results.put(("frame", renderer.render(request)))
        except Exception as error:
            results.put(("error", f"{type(error).__name__}: {error}"))


class SimUltrasoundSource:
    """``UltrasoundSource`` of the simulated world (``clock = "simulated"``: what is due is waited for, so a scan is
    reproducible whatever the machine's load)."""

    clock: SourceClock = "simulated"
    name = "sim"

    def __init__(self, world: SimWorld, startup_timeout_s: float = 120.0) -> None:
        c = world.config
        self.world = world
        self.frame_rate_hz = c.frame_rate_hz
        self._period_s = 1.0 / c.frame_rate_hz
        self._latency_s, self._lag_s = c.scanner_latency_s, c.image_lag_s
        self._inline: Renderer | None = None
        self._child: ChildProcess | None = None
        if c.rendering == "process":
            self._child = ChildProcess(
                _render_process, (str(c.phantom_dir), c.render_scale), "ultrasound rendering", startup_timeout_s
            )
        self._args = (Path(c.phantom_dir), c.render_scale)
        self._next_capture_s = 0.0
        self._seq = 0
        self._in_flight: deque[tuple[RenderRequest, float]] = deque()  # request, arrival time
        self._done: dict[int, Rendered] = {}
        self._received: list[float] = []
        self._capturing = False

    # --- UltrasoundSource ----------------------------------------------------------------------------------

    def start(self) -> None:
        if self._child is not None:
            self._child.start()
        else:
            self._inline = Renderer(*self._args)

    def ready(self) -> bool:
        if self._child is not None:
            return self._child.ready(UltrasoundSourceError)
        return self._inline is not None

    def poll(self, now_s: float) -> list[UltrasoundImage]:
        """Take an image whenever a frame period has passed on the world's clock, and deliver those whose latency
        has passed by ``now_s``. A scanner still starting sends nothing: waiting here for its first image would
        stall the control tick for the seconds a spawned renderer takes to start."""
        if self._child is not None and not self._child.ready(UltrasoundSourceError):
            return []
        truth = None
        world_s = self.world.robot.time_s
        while world_s + 1e-9 >= self._next_capture_s:
            truth = truth or self.world.probe_truth()
            self._capture(truth.time_s, truth.T_world_probe, truth.pressing_force_n)
            self._next_capture_s += self._period_s
            if self._next_capture_s < world_s:  # after a long gap (set-up): one frame now, not a burst
                self._next_capture_s = world_s + self._period_s
        delivered = []
        while self._in_flight and self._in_flight[0][1] <= now_s + 1e-9:
            request, arrival_s = self._in_flight.popleft()
            rendered = self._rendered(request.seq)
            self._received.append(arrival_s)
            delivered.append(
                UltrasoundImage(
                    seq=request.seq,
                    time_s=request.time_s + self._lag_s,
                    received_s=arrival_s,
                    pixels=rendered.pixels,
                    truth=rendered.truth,
                )
            )
        return delivered

    def stats(self) -> SourceStats:
        frames = len(self._received)
        span = self._received[-1] - self._received[0] if frames > 1 else 0.0
        return SourceStats(frames, 0, (frames - 1) / span if span > 0 else 0.0, 1e3 * self._latency_s)

    def close(self) -> None:
        if self._child is not None:
            self._child.close()
        self._inline = None

    # --- internals -------------------------------------------------------------------------------------------

    def _capture(self, time_s: float, T_world_probe: FloatArray, force_n: float) -> None:
        # The renderer draws the phantom as built; a breathing patient has moved since, so the probe is placed in the
        # moved body's frame at the image's instant (the world's clock).
        T_patient_probe = np.linalg.inv(self.world.T_world_patient_at(time_s)) @ T_world_probe
        request = RenderRequest(self._seq, time_s, T_patient_probe, max(force_n, 0.0))
        self._seq += 1
        self._in_flight.append((request, time_s + self._latency_s))
        if self._child is not None:
            self._child.requests.put(request)
        elif self._inline is not None:
            self._done[request.seq] = self._inline.render(request)
        else:
            raise UltrasoundSourceError("the simulated scanner has not been started")

    def _rendered(self, seq: int, timeout_s: float = 30.0) -> Rendered:
        if self._child is None:
            return self._done.pop(seq)
        deadline = time.monotonic() + timeout_s
        while seq not in self._done:
            kind, payload = self._child.get(max(0.0, deadline - time.monotonic()), UltrasoundSourceError)
            if kind == "error":
                raise UltrasoundSourceError(f"the simulated scanner failed: {payload}")
            self._done[payload.seq] = payload
        return self._done.pop(seq)
