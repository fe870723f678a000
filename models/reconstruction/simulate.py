"""A simulated tracked sweep: the probe slides up a phantom's spine, following the true spinous process laterally.

This is what the robot's lateral guidance does (it keeps the spinous process in the image centre), without the
robot: at each cranial position y the probe rests on the skin over the spinous-process line x(y) (the skin's
midline, a monotone cubic through the tips), normal to the skin, pressed in by ``force / contact stiffness``.
Detections are either the simulator's ground truth with realistic errors (:class:`DetectionNoise`) or those of a
real detector passed in. Used by the tests, the benchmark and the docs figures; the scan worker produces the same
:class:`~models.reconstruction.frames.FrameBatch` from the robot.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from models.phantom import Phantom
from models.reconstruction.frames import DetectionLike, FrameBatch, FrameDetection, TrackedFrame
from models.ultrasound import UltrasoundConfig, UltrasoundFrame, UltrasoundSimulator, probe_pose_on_skin
from models.ultrasound.poses import indentation_mm


@dataclass(frozen=True)
class DetectionNoise:
    """Errors added to the true spinous-process position: Gaussian lateral/depth jitter, misses, false alarms."""

    lateral_sd_mm: float = 0.8
    depth_sd_mm: float = 0.5
    miss_rate: float = 0.05  # a visible process is reported absent
    false_rate: float = 0.03  # a frame reports a process at a random place (whether or not one is visible)
    seed: int = 0


@dataclass(frozen=True)
class SweepConfig:
    """Where and how the simulated probe sweeps; lengths in mm, speed in mm/s, rate in frames/s."""

    step_mm: float = 0.3  # 3 mm/s at 10 frames/s (the paper's speed and frame rate)
    start_mm: float | None = None  # default: the caudal spinous-process tip minus margin_mm
    stop_mm: float | None = None  # default: the cranial tip plus margin_mm
    margin_mm: float = 15.0
    force_n: float = 10.0
    frame_rate_hz: float = 10.0
    render_scale: float = 1.0  # see UltrasoundConfig (0.5 renders at half resolution: faster, same 640 × 480)
    lateral_lag_mm: float = 0.0  # the guidance's steady lateral error (added to the probe's x)


def sweep_positions_mm(phantom: Phantom, config: SweepConfig) -> np.ndarray:
    """Cranial positions y [mm] of the frames, caudal to cranial."""
    y0, y1 = phantom.y_range_mm
    start = y0 - config.margin_mm if config.start_mm is None else config.start_mm
    stop = y1 + config.margin_mm if config.stop_mm is None else config.stop_mm
    return np.arange(start, stop + 1e-9, config.step_mm)


def simulate_sweep(
    phantom: Phantom,
    config: SweepConfig | None = None,
    *,
    noise: DetectionNoise | None = None,
    detector: Callable[[np.ndarray], DetectionLike] | None = None,
    simulator: UltrasoundSimulator | None = None,
    progress: Callable[[int], None] | None = None,
) -> FrameBatch:
    """Render the sweep; detections from ``detector(image)`` if given, else truth + ``noise`` (default noise)."""
    frames = list(iter_sweep(phantom, config, noise=noise, detector=detector, simulator=simulator))
    if progress is not None:
        progress(len(frames))
    return FrameBatch.from_frames(frames)


def iter_sweep(
    phantom: Phantom,
    config: SweepConfig | None = None,
    *,
    noise: DetectionNoise | None = None,
    detector: Callable[[np.ndarray], DetectionLike] | None = None,
    simulator: UltrasoundSimulator | None = None,
) -> Iterator[TrackedFrame]:
    """The sweep of :func:`simulate_sweep`, one frame at a time (for long sweeps: nothing is kept)."""
    cfg = config or SweepConfig()
    sim = simulator or UltrasoundSimulator(phantom, UltrasoundConfig(render_scale=cfg.render_scale))
    noise = noise or DetectionNoise()
    rng = np.random.default_rng(np.random.SeedSequence([noise.seed, phantom.spec.seed, 0x5EE9]))
    press_mm = indentation_mm(phantom, cfg.force_n)
    for i, y in enumerate(sweep_positions_mm(phantom, cfg)):
        x = float(phantom.skin.midline_mm(np.array(y))[0]) + cfg.lateral_lag_mm
        T = probe_pose_on_skin(phantom, x, float(y), press_mm=press_mm)
        us = sim.render(T, cfg.force_n)
        det = FrameDetection.of(detector(us.image)) if detector is not None else noisy_truth(us, noise, rng)
        yield TrackedFrame(us.image, us.T_patient_probe, i / cfg.frame_rate_hz, cfg.force_n, det)


def noisy_truth(frame: UltrasoundFrame, noise: DetectionNoise, rng: np.random.Generator) -> FrameDetection:
    """The detection a good detector would give for this frame: the true process plus jitter, misses, false alarms."""
    g = frame.geometry
    if rng.random() < noise.false_rate:
        col = g.centre_col + rng.uniform(-30.0, 30.0) / g.pixel_mm
        row = rng.uniform(0.2, 0.8) * g.height_px
        return FrameDetection(True, float(rng.uniform(0.5, 0.8)), float(col), float(row), float(g.lateral_mm(col)))
    sp = frame.spinous
    if not frame.sp_in_view or sp is None or rng.random() < noise.miss_rate:
        return FrameDetection(False, float(rng.uniform(0.0, 0.3)), g.centre_col, g.height_px / 2.0, 0.0)
    col = sp.col_px + rng.normal(0.0, noise.lateral_sd_mm) / g.pixel_mm
    row = sp.row_px + rng.normal(0.0, noise.depth_sd_mm) / g.pixel_mm
    return FrameDetection(True, float(rng.uniform(0.7, 1.0)), float(col), float(row), float(g.lateral_mm(col)))
