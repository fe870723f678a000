"""``sonospine sim us-server``: a PLUS-like OpenIGTLink streamer of simulated B-mode frames, in its own process.

It renders the phantom's ultrasound (``models.ultrasound``) at ``rate_hz`` and serves each frame as PLUS Server does:
an IMAGE ``Image_Reference`` (uint8, 640 × 480 as one slice, stamped when the frame was taken, seconds since 1970; its
matrix the image-to-reference transform in the phantom's frame [mm]) and a TRANSFORM ``ProbeToReference``. A frame
is rendered whether or not a client listens, as a scanner does; when rendering falls behind the rate, the late
frames are skipped (gaps in the stamps, which the ``igtl`` source counts as dropped).

The probe pose, for now, is scripted, not learnt from a simulated arm's telemetry: ``fixed`` (one pose, e.g. over a
level's spinous process) or ``sweep`` (the probe's face centre moves on the skin in a straight line from one level's
spinous process tip to another's at ``speed_mm_s``, then back, pressed by ``force_n``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from controller.interop.igtl import IgtlServer
from controller.interop.slicer_stream import T_reference_probe_mm
from controller.sensing.calibration import ProbeCalibration

PoseMode = Literal["fixed", "sweep"]


@dataclass(frozen=True)
class StreamerConfig:
    phantom_spec: Path
    host: str = "127.0.0.1"
    port: int = 18944
    device_name: str = "Image_Reference"
    probe_device: str = "ProbeToReference"
    rate_hz: float = 10.0
    pose: PoseMode = "sweep"
    level: str = "T8"  # the fixed pose's level
    sweep_from: str = "T12"
    sweep_to: str = "T5"
    speed_mm_s: float = 10.0
    force_n: float = 9.0
    duration_s: float | None = None  # None: until interrupted
    render_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (0.5 <= self.rate_hz <= 60.0):
            raise ValueError(f"--rate-hz={self.rate_hz} is outside 0.5–60 Hz")
        if not (0.5 <= self.speed_mm_s <= 100.0):
            raise ValueError(f"--speed={self.speed_mm_s} mm/s is outside 0.5–100 mm/s")
        if not (0.0 <= self.force_n <= 30.0):
            raise ValueError(f"--force={self.force_n} N is outside 0–30 N")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"--duration-s={self.duration_s} must be > 0")
        if self.pose not in ("fixed", "sweep"):
            raise ValueError(f"--pose={self.pose!r}; allowed: fixed, sweep")


class PoseScript:
    """T_patient_probe (4, 4) [m] at a time since the start [s]: the fixed pose, or the back-and-forth sweep."""

    def __init__(self, phantom: Any, config: StreamerConfig) -> None:
        from models.ultrasound import probe_pose_on_skin

        self._on_skin = probe_pose_on_skin
        self.phantom = phantom
        self.press_mm = config.force_n / phantom.contact_stiffness_n_m * 1e3
        levels = [v.level for v in phantom.vertebrae]
        names = (config.level,) if config.pose == "fixed" else (config.sweep_from, config.sweep_to)
        for name in names:
            if name.upper() not in levels:
                raise ValueError(f"level {name!r} is not in this phantom; allowed: {', '.join(levels)}")
        tips = [np.asarray(phantom.vertebra(n.upper()).sp_tip_mm, dtype=float)[:2] for n in names]
        self.start_mm, self.end_mm = tips[0], tips[-1]
        length_mm = float(np.linalg.norm(self.end_mm - self.start_mm))
        self.leg_s = length_mm / config.speed_mm_s if length_mm > 0 else math.inf
        self.fixed = config.pose == "fixed"
        self._fixed_T = self._at(self.start_mm)

    def __call__(self, t_s: float) -> np.ndarray:
        if self.fixed or not math.isfinite(self.leg_s):
            return self._fixed_T
        phase = (t_s / self.leg_s) % 2.0
        fraction = phase if phase <= 1.0 else 2.0 - phase
        return self._at(self.start_mm + fraction * (self.end_mm - self.start_mm))

    def _at(self, xy_mm: np.ndarray) -> np.ndarray:
        return np.asarray(self._on_skin(self.phantom, float(xy_mm[0]), float(xy_mm[1]), press_mm=self.press_mm))

    def describe(self) -> str:
        if self.fixed:
            return f"fixed over the spinous process tip at ({self.start_mm[0]:.1f}, {self.start_mm[1]:.1f}) mm"
        return (
            f"sweep on the skin from ({self.start_mm[0]:.1f}, {self.start_mm[1]:.1f}) to "
            f"({self.end_mm[0]:.1f}, {self.end_mm[1]:.1f}) mm and back, {self.leg_s:.1f} s a leg"
        )


@dataclass
class StreamerSummary:
    frames: int = 0
    skipped: int = 0  # frame times missed because rendering fell behind
    render_ms_median: float = math.nan


def serve(config: StreamerConfig, announce: Callable[[dict[str, Any]], None]) -> StreamerSummary:
    """Render and serve until ``duration_s`` has passed (or KeyboardInterrupt); ``announce`` gets the bound address
    once the server listens (port 0 picks a free one)."""
    import pyigtl

    from models.phantom import build_phantom, load_spec
    from models.ultrasound import UltrasoundConfig, UltrasoundSimulator

    phantom = build_phantom(load_spec(config.phantom_spec))
    simulator = UltrasoundSimulator(phantom, UltrasoundConfig(render_scale=config.render_scale))
    script = PoseScript(phantom, config)
    T_probe_image_mm = ProbeCalibration("us-server", "sim").T_probe_image_mm()  # the simulator's 640 × 480 grid
    server = IgtlServer(config.host, config.port)
    announce(
        {
            "listening": {"host": config.host, "port": server.port},
            "device_name": config.device_name,
            "rate_hz": config.rate_hz,
            "pose": script.describe(),
        }
    )
    summary, render_ms = StreamerSummary(), []
    period_s = 1.0 / config.rate_hz
    start = time.monotonic()
    next_s = start
    try:
        while config.duration_s is None or time.monotonic() - start < config.duration_s:
            now = time.monotonic()
            if now < next_s:
                time.sleep(next_s - now)
            stamp_s, t_s = time.time(), time.monotonic() - start  # the frame is taken now
            T_patient_probe = script(t_s)
            t0 = time.perf_counter()
            frame = simulator.render(T_patient_probe, config.force_n)
            render_ms.append((time.perf_counter() - t0) * 1e3)
            T_ref_probe = T_reference_probe_mm(T_patient_probe)
            server.send(
                pyigtl.ImageMessage(
                    np.ascontiguousarray(frame.image)[np.newaxis],
                    ijk_to_world_matrix=T_ref_probe @ T_probe_image_mm,
                    world_coordinate_system="ras",
                    timestamp=stamp_s,
                    device_name=config.device_name,
                )
            )
            server.send(pyigtl.TransformMessage(T_ref_probe, timestamp=stamp_s, device_name=config.probe_device))
            summary.frames += 1
            next_s += period_s
            behind = math.floor((time.monotonic() - next_s) / period_s)
            if behind > 0:  # a scanner does not send a burst of old frames: it skips them
                summary.skipped += behind
                next_s += behind * period_s
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    summary.render_ms_median = float(np.median(render_ms)) if render_ms else math.nan
    return summary


def announce_json(document: dict[str, Any]) -> None:
    print(json.dumps(document), flush=True)
