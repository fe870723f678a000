"""Where the xArm driver's wrench comes from: a pluggable ``WrenchSource`` (the FT300, or the arm's own sensor).

A source reports the sensor-frame wrench with its bias removed; ``ToolMount`` turns it into what
``Observation.wrench_world`` promises: the wrench the environment exerts on the probe, at the tip, world axes,
without the probe's own weight.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from controller.errors import XArmCommandFailed
from controller.robots.ft300 import FT300Sensor
from controller.robots.xarm.sdk import XArmSdk

FloatArray = npt.NDArray[np.float64]
GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -9.81])
XARM_FT_PERIOD_S = 0.01  # the box refreshes its own F/T sensor's data with its report stream (100 Hz as configured)


@dataclass(frozen=True)
class WrenchReading:
    wrench_sensor: FloatArray  # (6,) [N, N·m] bias removed, sensor frame
    seq: int  # rises with every new sample; unchanged = stale


class WrenchSource(Protocol):
    @property
    def period_s(self) -> float:
        """[s] the sensor's nominal sample period (what the safety layer's stale rule counts in)."""
        ...

    def start(self) -> None: ...
    def read(self) -> WrenchReading:
        """The newest sample; never blocks."""
        ...

    def zero(self) -> None:
        """Take the present reading as the bias (probe in free air)."""
        ...

    def stop(self) -> None: ...


class FT300WrenchSource:
    """The Robotiq FT300 between flange and probe."""

    def __init__(self, sensor: FT300Sensor) -> None:
        self.sensor = sensor
        self._last = WrenchReading(np.full(6, np.nan), 0)

    @property
    def period_s(self) -> float:
        return 1.0 / self.sensor.config.expected_rate_hz

    def start(self) -> None:
        self.sensor.start()

    def read(self) -> WrenchReading:
        sample = self.sensor.poll()
        if sample is not None and sample.seq != self._last.seq:
            self._last = WrenchReading(np.array(sample.wrench_sensor), sample.seq)
        return self._last

    def zero(self) -> None:
        self.sensor.zero()
        sample = self.sensor.poll()  # the newest sample again, now with the new bias (same seq: no new frame)
        if sample is not None:
            self._last = WrenchReading(np.array(sample.wrench_sensor), sample.seq)

    def stop(self) -> None:
        self.sensor.stop()


class XArmFtWrenchSource:
    """The xArm's own six-axis F/T sensor, read through the SDK (already load- and offset-compensated)."""

    def __init__(self, sdk: XArmSdk, period_s: float = XARM_FT_PERIOD_S) -> None:
        """``period_s``: how often the box refreshes the sensor's data the SDK reads (its report rate, as set on
        the box); the stale rule allows three such periods without a change."""
        self.sdk = sdk
        self.period_s = period_s
        self._seq = 0
        self._last: tuple[float, ...] | None = None
        self._reading = WrenchReading(np.full(6, np.nan), 0)

    def start(self) -> None:
        _check(self.sdk.set_ft_sensor_enable(1), "set_ft_sensor_enable(1)")

    def read(self) -> WrenchReading:
        code, data = self.sdk.get_ft_sensor_data()
        _check(code, "get_ft_sensor_data")
        values = tuple(float(x) for x in data[:6])
        # The SDK has no sample counter; an identical reading is taken as no new sample.
        if values != self._last:
            self._last = values
            self._seq += 1
            self._reading = WrenchReading(np.array(values), self._seq)
        return self._reading

    def zero(self) -> None:
        _check(self.sdk.set_ft_sensor_zero(), "set_ft_sensor_zero")

    def stop(self) -> None:
        self.sdk.set_ft_sensor_enable(0)


def _check(code: int, call: str) -> None:
    if code != 0:
        raise XArmCommandFailed(f"xArm F/T sensor call {call} returned code {code}; expected 0")


@dataclass(frozen=True)
class ToolMount:
    """How the F/T sensor sits relative to the probe tip, and the weight it carries below it.

    ``R_probe_sensor`` / ``p_probe_sensor_m``: the sensor frame in the probe-tip frame. ``mass_kg`` and
    ``com_sensor_m``: the probe (and holder) below the sensor, centre of mass in sensor axes.
    """

    R_probe_sensor: FloatArray = field(default_factory=lambda: np.eye(3))
    p_probe_sensor_m: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, -0.15]))
    mass_kg: float = 0.35
    com_sensor_m: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 0.07]))

    def gravity_wrench_sensor(self, R_world_sensor: FloatArray) -> FloatArray:
        """(6,) the tool's weight as the sensor feels it, sensor axes, about the sensor origin."""
        f = R_world_sensor.T @ (self.mass_kg * GRAVITY_WORLD_M_S2)
        return np.concatenate([f, np.cross(self.com_sensor_m, f)])

    def environment_wrench_world(
        self, wrench_sensor: FloatArray, R_world_probe: FloatArray, R_world_sensor_at_zero: FloatArray
    ) -> FloatArray:
        """(6,) environment on probe, at the tip, world axes. The bias was taken at ``R_world_sensor_at_zero``."""
        R_world_sensor = R_world_probe @ self.R_probe_sensor
        w = (
            wrench_sensor
            - self.gravity_wrench_sensor(R_world_sensor)
            + self.gravity_wrench_sensor(R_world_sensor_at_zero)
        )
        f_probe = self.R_probe_sensor @ w[:3]
        tau_tip_probe = self.R_probe_sensor @ w[3:] + np.cross(self.p_probe_sensor_m, f_probe)
        return np.concatenate([R_world_probe @ f_probe, R_world_probe @ tau_tip_probe])


__all__ = [
    "FT300WrenchSource",
    "ToolMount",
    "WrenchReading",
    "WrenchSource",
    "XArmFtWrenchSource",
]
