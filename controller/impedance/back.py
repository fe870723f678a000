"""A small parametric back surface for the simulated expert, in the phantom's patient frame P.

P follows ``models.phantom``: x to the patient's right, y cranial, z posterior; metres here. The patient lies
prone, so the back faces up. y = 0 is the caudal end of the scan (L5 level), y = ``length_m`` the cranial end;
z = 0 is the skin at the midline there.

Shape (all smooth, so the probe's normal and the expert's path are differentiable):

- sagittal profile: a lumbar lordosis (a dip of ``lordosis_m`` at y ≈ 0.07 m) and a thoracic kyphosis
  (a hump of ``kyphosis_m`` at y ≈ 0.28 m);
- across the back: a torso of radius ``torso_radius_m`` with the paraspinal groove along the midline;
- the spinous-process line wanders laterally (a scoliotic curve, ``midline_shift_m`` at mid-length).

Tissue: soft tissue over the spinous processes is thick in the lumbar region and thin over the thoracic
spine; ``bony_weight(y)`` goes smoothly from 0 (thick soft tissue) to 1 (bone just below the skin) between
``soft_end_y_m`` and ``bony_start_y_m``. It is what makes the simulated expert tight or dispersed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class BackSurface(Protocol):
    """What the simulated expert needs from a back: skin height and normal in P, the spine line, the tissue."""

    @property
    def length_m(self) -> float: ...

    def skin_height_m(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray: ...

    def skin_normal(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        """(..., 3) outward unit normal in P."""
        ...

    def midline_x_m(self, y_m: FloatArray) -> FloatArray: ...

    def bony_weight(self, y_m: FloatArray) -> FloatArray:
        """0 where soft tissue is thick, 1 where bone lies just below the skin."""
        ...


def _smoothstep(u: FloatArray) -> FloatArray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class ParametricBack:
    length_m: float = 0.40
    lordosis_m: float = 0.010
    kyphosis_m: float = 0.020
    torso_radius_m: float = 0.25
    groove_depth_m: float = 0.003
    groove_width_m: float = 0.015
    midline_shift_m: float = 0.008
    soft_end_y_m: float = 0.12
    bony_start_y_m: float = 0.22
    soft_tissue_m: tuple[float, float] = (0.035, 0.010)  # depth over the spinous processes: lumbar, thoracic

    def _sagittal(self, y: FloatArray) -> FloatArray:
        return self.kyphosis_m * np.exp(-0.5 * ((y - 0.28) / 0.08) ** 2) - self.lordosis_m * np.exp(
            -0.5 * ((y - 0.07) / 0.05) ** 2
        )

    def _sagittal_slope(self, y: FloatArray) -> FloatArray:
        return -self.kyphosis_m * (y - 0.28) / 0.08**2 * np.exp(-0.5 * ((y - 0.28) / 0.08) ** 2) + self.lordosis_m * (
            y - 0.07
        ) / 0.05**2 * np.exp(-0.5 * ((y - 0.07) / 0.05) ** 2)

    def _offset0(self) -> float:
        return float(self._sagittal(np.array(0.0)) - self.groove_depth_m)

    def skin_height_m(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        u = x - self.midline_x_m(y)
        groove = self.groove_depth_m * np.exp(-0.5 * (u / self.groove_width_m) ** 2)
        return self._sagittal(y) - x**2 / (2.0 * self.torso_radius_m) - groove - self._offset0()

    def skin_normal(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        u = x - self.midline_x_m(y)
        g = np.exp(-0.5 * (u / self.groove_width_m) ** 2)
        dgroove_du = -self.groove_depth_m * g * u / self.groove_width_m**2
        dz_dx = -x / self.torso_radius_m - dgroove_du
        dz_dy = self._sagittal_slope(y) + dgroove_du * self.midline_slope(y)
        n = np.stack([-dz_dx, -dz_dy, np.ones_like(dz_dx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def midline_x_m(self, y_m: FloatArray) -> FloatArray:
        return self.midline_shift_m * np.sin(np.pi * np.asarray(y_m, dtype=float) / self.length_m)

    def midline_slope(self, y_m: FloatArray) -> FloatArray:
        y = np.asarray(y_m, dtype=float)
        return self.midline_shift_m * np.pi / self.length_m * np.cos(np.pi * y / self.length_m)

    def bony_weight(self, y_m: FloatArray) -> FloatArray:
        y = np.asarray(y_m, dtype=float)
        return _smoothstep((y - self.soft_end_y_m) / (self.bony_start_y_m - self.soft_end_y_m))

    def soft_tissue_depth_m(self, y_m: FloatArray) -> FloatArray:
        thick, thin = self.soft_tissue_m
        return thick + (thin - thick) * self.bony_weight(y_m)


@dataclass(frozen=True)
class PhantomBack:
    """A ``models.phantom.Phantom``'s back, with the expert's tissue map read from its vertebral levels.

    The phantom's soft tissue over the spinous processes has one depth along the spine, but a back does not
    feel the same everywhere: over the thoracic spine ribs and spinous processes lie under thin tissue, the
    lumbar region is padded by the paraspinal muscle mass. ``bony_weight`` is 0 caudal of ``soft_end_level``'s
    spinous-process tip, 1 cranial of ``bony_start_level``'s, smooth in between (the thoracolumbar junction).
    """

    phantom: Any
    soft_end_level: str = "L2"
    bony_start_level: str = "T11"

    @property
    def length_m(self) -> float:
        return float(self.phantom.y_range_mm[1]) / 1000.0

    def skin_height_m(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        return np.asarray(self.phantom.skin_height_m(x_m, y_m), dtype=np.float64)

    def skin_normal(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        return np.asarray(self.phantom.skin_normal(x_m, y_m), dtype=np.float64)

    def midline_x_m(self, y_m: FloatArray) -> FloatArray:
        x_mid_mm, _ = self.phantom.skin.midline_mm(np.asarray(y_m, dtype=float) * 1000.0)
        return np.asarray(x_mid_mm, dtype=np.float64) / 1000.0

    def _tip_y_m(self, level: str) -> float:
        return float(self.phantom.vertebra(level).sp_tip_mm[1]) / 1000.0

    def bony_weight(self, y_m: FloatArray) -> FloatArray:
        lo, hi = self._tip_y_m(self.soft_end_level), self._tip_y_m(self.bony_start_level)
        return _smoothstep((np.asarray(y_m, dtype=float) - lo) / (hi - lo))


def default_phantom_back() -> PhantomBack:
    """The simulated expert's default patient: a right thoracic curve of 25° over T5–T12, scanned T3–L5."""
    from models.phantom import build_phantom, parse_spec

    spec = parse_spec(
        {
            "schema": "sonospine.phantom/1",
            "name": "demo-right-thoracic-25",
            "levels": {"from": "T3", "to": "L5"},
            "curves": [{"upper": "T5", "lower": "T12", "cobb_deg": 25.0}],
            "tissue_depth_mm": 20.0,
            "bmi": 22.0,
            "seed": 0,
        }
    )
    return PhantomBack(build_phantom(spec))
