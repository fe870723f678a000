"""Ultrasound sources: what the system gets from a scanner is a stream of timestamped images, nothing more.

A source is the simulated probe (``controller.world``), an OpenIGTLink client (PLUS Server) or a frame grabber.
Each image carries the source's own timestamp on the robot's clock; where the probe was at that moment is the
system's business (``PoseHistory`` and the probe's temporal calibration), not the source's.

``clock`` tells the scan job how to treat a source: ``"simulated"`` sources run on the simulated robot's clock, so
the job waits (in wall-clock time) for what is due at a simulated instant and a scan is reproducible whatever the
machine's load; ``"wall"`` sources (real scanners) are never waited for: what has arrived is used, and a source that
stops sending is silence to the safety monitor's detector watchdog (hold, then stop).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

SourceClock = Literal["simulated", "wall"]


@dataclass(frozen=True)
class FrameTruth:
    """What a simulated world knows about a frame; rides along for scoring only, never into a decision."""

    lateral_mm: float | None  # the spinous process's true offset from the image centre line (+ towards probe +x)
    level: str | None  # the vertebra whose process is in the plane


@dataclass(frozen=True)
class UltrasoundImage:
    """One image as the scanner delivered it.

    ``pixels`` (rows, columns), uint8 or uint16, in the source's own geometry (the probe's spatial calibration maps
    it to the probe frame); ``time_s`` the source's timestamp on the robot clock [s], before the image lag of the
    temporal calibration is taken off; ``received_s`` when the system got it (same clock); ``seq`` counts the
    source's frames (gaps are dropped frames)."""

    seq: int
    time_s: float
    received_s: float
    pixels: npt.NDArray[np.uint8] | npt.NDArray[np.uint16]
    truth: FrameTruth | None = None


@dataclass(frozen=True)
class SourceStats:
    """How a source is doing: frames received, frames lost, the measured rate and the delivery latency."""

    frames: int
    dropped: int
    rate_hz: float
    latency_ms_median: float


@runtime_checkable
class UltrasoundSource(Protocol):
    name: str
    clock: SourceClock
    frame_rate_hz: float  # the nominal rate

    def start(self) -> None:
        """Begin starting up; returns at once (``ready`` says when images flow)."""

    def ready(self) -> bool:
        """Whether images flow; raises ``UltrasoundSourceError`` if the source cannot start."""

    def poll(self, now_s: float) -> list[UltrasoundImage]:
        """The images that arrived up to ``now_s`` (robot clock), oldest first. Never blocks for a ``"wall"``
        source; a ``"simulated"`` source may wait for what its simulated clock says is due."""

    def stats(self) -> SourceStats: ...

    def close(self) -> None:
        """Stop and release; safe to call twice."""


def stats_from(received_s: list[float], latencies_s: list[float], seqs: list[int]) -> SourceStats:
    """Stats from the receive times, delivery latencies and sequence numbers a source has seen (its last ones)."""
    frames = len(received_s)
    rate = (frames - 1) / (received_s[-1] - received_s[0]) if frames > 1 and received_s[-1] > received_s[0] else 0.0
    dropped = (seqs[-1] - seqs[0] + 1 - len(seqs)) if seqs else 0
    latency = float(np.median(latencies_s)) * 1e3 if latencies_s else float("nan")
    return SourceStats(frames=frames, dropped=max(dropped, 0), rate_hz=rate, latency_ms_median=latency)
