"""Typed configuration of the simulated world: the phantom on the table, the scanner, the camera, the technician."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from controller.errors import ConfigError

PATIENT_ORIGIN_WORLD_M = (0.42, -0.19, 0.06)  # the L5 spinous-process tip over the table, robot frame
PHANTOMS_DIR = Path(__file__).resolve().parent / "phantoms"
DEFAULT_PHANTOM_SPEC = PHANTOMS_DIR / "right-thoracic-30.json"  # the demo's patient: right thoracic 30°, T5–T12
EVALUATION_SET = PHANTOMS_DIR / "evaluation"  # held-out phantoms of `sonospine eval scans`


class WorldError(ConfigError):
    """The simulated world cannot be built as configured (no phantom, an impossible sensor setting)."""


@dataclass(frozen=True)
class DepthCameraConfig:
    """A RealSense D435-class depth camera on a stand at the head end of the table, looking at the back.

    Depth noise grows with the square of the distance (stereo: σ_z = z² · σ_disparity / (f · baseline)), ~1.4 mm
    at 0.5 m; pixels whose surface is seen at a grazing angle, or that fall in the random dropout, are missing."""

    name: str = "sim-d435"
    eye_world_m: tuple[float, float, float] = (0.45, 0.45, 0.58)
    target_world_m: tuple[float, float, float] = (0.42, 0.02, 0.08)
    width_px: int = 640
    height_px: int = 480
    vertical_fov_deg: float = 58.0
    baseline_m: float = 0.050
    disparity_noise_px: float = 0.12
    grazing_limit_deg: float = 75.0
    dropout: float = 0.01
    min_range_m: float = 0.2
    max_range_m: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (8 <= self.width_px <= 1920 and 8 <= self.height_px <= 1080):
            raise WorldError(f"camera {self.width_px}×{self.height_px} px is not allowed (8–1920 × 8–1080)")
        if not 20.0 <= self.vertical_fov_deg <= 120.0:
            raise WorldError(f"camera vertical_fov_deg={self.vertical_fov_deg}; allowed 20–120°")
        if self.disparity_noise_px < 0 or not 0 <= self.dropout < 1:
            raise WorldError("camera disparity_noise_px must be >= 0 and dropout in [0, 1)")


@dataclass(frozen=True)
class TechnicianConfig:
    """The simulated technician who marks the scan region: places the probe on the skin over the start and end
    vertebrae's spinous processes, each mark off by a seeded error of ``error_mm`` (standard deviation per axis
    along the skin; palpating a spinous process through soft tissue is good to a few millimetres)."""

    start_level: str = "L5"
    end_level: str = "T1"
    error_mm: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.error_mm) and 0 <= self.error_mm <= 20):
            raise WorldError(f"technician error_mm={self.error_mm}; allowed 0–20 mm")


@dataclass(frozen=True)
class WorldConfig:
    """The phantom on the simulated table and how the simulated sensors behave.

    ``image_lag_s``: the simulated scanner stamps each image this late (what the probe's temporal calibration has
    to find); ``scanner_latency_s``: when an image reaches the system after it was taken."""

    phantom_dir: Path
    patient_origin_world_m: tuple[float, float, float] = PATIENT_ORIGIN_WORLD_M
    skin_friction_mu: float = 0.05  # probe on gel-covered skin
    frame_rate_hz: float = 10.0
    render_scale: float = 0.25  # formed at 0.5 mm and upsampled to 640 × 480 (see bench ultrasound)
    rendering: Literal["process", "inline"] = "process"
    scanner_latency_s: float = 0.08
    image_lag_s: float = 0.0
    camera: DepthCameraConfig = field(default_factory=DepthCameraConfig)
    technician: TechnicianConfig = field(default_factory=TechnicianConfig)
    park_height_m: float = 0.30  # the arm waits with the probe this high above the lumbar back

    def __post_init__(self) -> None:
        if not Path(self.phantom_dir).is_dir():
            raise WorldError(f"phantom_dir={self.phantom_dir} is not a folder (make one with `sonospine phantom make`)")
        if not 0 <= self.skin_friction_mu <= 1:
            raise WorldError(f"skin_friction_mu={self.skin_friction_mu}; allowed 0 <= μ <= 1")
        if not 1 <= self.frame_rate_hz <= 60:
            raise WorldError(f"frame_rate_hz={self.frame_rate_hz}; allowed 1–60 Hz")
        if self.rendering not in ("process", "inline"):
            raise WorldError(f"rendering={self.rendering!r} is not known; allowed: process, inline")
        if not 0 <= self.image_lag_s <= self.scanner_latency_s <= 0.5:
            raise WorldError(
                f"image_lag_s={self.image_lag_s}, scanner_latency_s={self.scanner_latency_s}: need "
                "0 <= image_lag_s <= scanner_latency_s <= 0.5 s (an image cannot arrive before its stamp)"
            )
        if not 0.1 <= self.park_height_m <= 0.45:
            raise WorldError(f"park_height_m={self.park_height_m}; allowed 0.1–0.45 m")

    @classmethod
    def from_json(cls, phantom_dir: Path, overrides: dict[str, Any]) -> WorldConfig:
        """The world of ``phantom_dir`` with settings from JSON (worker parameters), nested groups as objects."""
        known = {f.name for f in fields(cls)} - {"phantom_dir"}
        unknown = set(overrides) - known
        if unknown:
            raise WorldError(f"world: unknown setting(s) {sorted(unknown)}; allowed: {sorted(known)}")
        values = dict(overrides)
        for name, group in (("camera", DepthCameraConfig), ("technician", TechnicianConfig)):
            if isinstance(values.get(name), dict):
                try:
                    values[name] = group(**values[name])
                except TypeError as error:
                    raise WorldError(f"world.{name}: {error}") from error
        for name in ("patient_origin_world_m",):
            if name in values:
                values[name] = tuple(values[name])
        return cls(phantom_dir=Path(phantom_dir), **values)
