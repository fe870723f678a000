"""Keeping the probe normal to the skin from the contact itself, when the fitted back is off.

The orientation reference comes from the back fitted to the depth camera's points; a fit can be tilted (a camera
seeing the back at a slant, a patient who moved). While the probe presses, the F/T wrench tells whether the face
sits flat, about each of the face's two axes:

- about the probe's y axis (tipping the 80 mm aperture): the pressure under the face is lopsided, so the contact
  force's centre of pressure moves off the face centre, ``x_cop = −M_y / F``: a flat face has it at the centre.
  This is the face's own definition of "normal" on a back that curves under an 80 mm face;
- about the probe's x axis (tipping the 15 mm elevation, too narrow for its moment to be a reliable measure): the
  skin pushes along its own normal, so the force's direction is the normal — once the probe's own friction on the
  gel is taken off it (the controller's friction model: μ times the pressing force, against the probe's sliding
  velocity, regularised below ``slip_speed_m_s``; the velocity from the probe's positions).

``NormalCorrection`` integrates both tilts into a correction rotation of the reference about the probe's x and y
axes (the twist is the sweep's business), at a bounded rate and up to a bounded angle; it holds while the force is
too small to measure anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controller.errors import ConfigError
from controller.types import FloatArray


@dataclass(frozen=True)
class NormalCorrectionConfig:
    rate_per_s: float = 1.5  # the correction closes this fraction of the measured tilt per second (1/τ)
    max_rate_deg_s: float = 4.0  # ... never faster than this (an orientation change under pressure is felt)
    max_angle_deg: float = 15.0  # a fit more than this off is a wrong fit: the correction saturates
    min_force_n: float = 2.0  # below this the force's direction is not a measurement of the normal
    filter_s: float = 0.1  # low-pass of the measured direction (F/T noise)
    slip_speed_m_s: float = 5e-4  # friction reaches μ·N above this sliding speed
    cop_per_rad_m: float = 0.2  # centre-of-pressure offset per radian of tip (a soft back under 80 mm, ~2 mm deep)
    velocity_filter_s: float = 0.02

    def __post_init__(self) -> None:
        for name in (
            "rate_per_s", "max_rate_deg_s", "max_angle_deg", "min_force_n", "filter_s", "slip_speed_m_s",
            "velocity_filter_s", "cop_per_rad_m",
        ):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"normal correction {name}={value} must be a finite number > 0")
        if self.max_angle_deg > 30.0:
            raise ConfigError(f"normal correction max_angle_deg={self.max_angle_deg}; allowed (0, 30]")


class NormalCorrection:
    """The correction of the orientation reference, a rotation about the probe's x and y axes (``delta_rad``)."""

    def __init__(self, friction_mu: float, config: NormalCorrectionConfig | None = None) -> None:
        self.config = config or NormalCorrectionConfig()
        self.friction_mu = friction_mu
        self.delta_rad = np.zeros(3)  # body-frame rotation vector of the reference (z stays 0)
        self._normal = np.zeros(3)  # filtered measured outward normal, world
        self._max_angle = math.radians(self.config.max_angle_deg)
        self._max_step_rate = math.radians(self.config.max_rate_deg_s)
        self._R = np.eye(3)
        self._p_last: FloatArray | None = None
        self._v = np.zeros(3)  # filtered probe velocity, world [m/s]
        self._cop_m = 0.0  # filtered centre of pressure along the probe's x axis [m]

    @property
    def angle_deg(self) -> float:
        return math.degrees(float(np.linalg.norm(self.delta_rad)))

    def apply(self, R_world_ref: FloatArray) -> FloatArray:
        """(3, 3) the corrected orientation reference: ``R_world_ref`` turned by the correction (body frame)."""
        np.matmul(R_world_ref, pin.exp3(self.delta_rad), out=self._R)
        return self._R

    def update(
        self, R_world_probe: FloatArray, p_world_probe_m: FloatArray, wrench_world: FloatArray, dt_s: float
    ) -> None:
        """One tick: the measured contact wrench (on the probe, at the tip, world axes) against the probe's axis."""
        force_world_n = wrench_world[:3]
        c = self.config
        axis_out = -R_world_probe[:, 2]  # the probe's outward axis; aligned, it is the skin's outward normal
        self._track_velocity(p_world_probe_m, axis_out, dt_s)
        pressing = float(force_world_n @ axis_out)
        if pressing < c.min_force_n:
            return
        # The force without the probe's own friction on the gel (it acts against the sliding velocity).
        speed = float(np.linalg.norm(self._v))
        slide = self._v * (min(speed / c.slip_speed_m_s, 1.0) / speed) if speed > 1e-9 else np.zeros(3)
        normal = force_world_n + self.friction_mu * pressing * slide
        normal = normal / np.linalg.norm(normal)
        if not self._normal.any():
            self._normal[:] = normal
        else:
            a = min(dt_s / c.filter_s, 1.0)
            self._normal += a * (normal - self._normal)
        n = R_world_probe.T @ (self._normal / np.linalg.norm(self._normal))  # in the probe frame
        moment = R_world_probe.T @ wrench_world[3:]
        a = min(dt_s / c.filter_s, 1.0)
        self._cop_m += a * (-moment[1] / pressing - self._cop_m)
        # About x: the rotation (body frame) taking the outward axis −z towards n is (−z) × n = (n_y, −n_x, 0).
        # About y: turn the face towards the side that presses less, until the centre of pressure is centred.
        error = np.array([n[1], -self._cop_m / c.cop_per_rad_m, 0.0])
        step = c.rate_per_s * error * dt_s
        limit = self._max_step_rate * dt_s
        size = float(np.linalg.norm(step))
        if size > limit:
            step *= limit / size
        self.delta_rad += step
        angle = float(np.linalg.norm(self.delta_rad))
        if angle > self._max_angle:
            self.delta_rad *= self._max_angle / angle

    def _track_velocity(self, p_world_m: FloatArray, axis_out: FloatArray, dt_s: float) -> None:
        """The probe's sliding velocity in the face's plane, from its positions (filtered)."""
        if self._p_last is None:
            self._p_last = np.array(p_world_m, dtype=float)
            return
        v = (p_world_m - self._p_last) / dt_s
        self._p_last[:] = p_world_m
        v -= (v @ axis_out) * axis_out
        self._v += min(dt_s / self.config.velocity_filter_s, 1.0) * (v - self._v)
