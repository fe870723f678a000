"""Faults of the F/T stream: frozen, NaN, saturated. Each corrupts what the job reads, not the world."""

from __future__ import annotations

import abc
import math
from dataclasses import replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from controller.faults.base import Fault, FaultCategory
from controller.robots.base import Observation
from controller.safety import Rule
from controller.types import FloatArray

if TYPE_CHECKING:
    from controller.faults.rig import FaultRig
    from controller.scan.job import ScanJob

# The FT300's measuring range (Robotiq FT 300 datasheet): ±300 N on each force axis, ±30 N·m on each moment axis.
FT300_RANGE_FORCE_N = 300.0
FT300_RANGE_TORQUE_NM = 30.0


class SensorFault(Fault):
    """A fault of the F/T stream: ``corrupt`` turns each true observation into what the job reads."""

    category: ClassVar[FaultCategory] = "sensor"

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        rig.robot.sensor_faults.append(self)

    def corrupt(self, obs: Observation) -> Observation:
        if self.onset_s is None:
            self.onset_s = obs.time_s
        return self._corrupt(obs)

    @abc.abstractmethod
    def _corrupt(self, obs: Observation) -> Observation: ...


class FrozenSensor(SensorFault):
    """The F/T stream stops: from the onset the wrench and its sample counter never change again."""

    name = "frozen_sensor"
    stop_rules = (Rule.SENSOR_STALE,)
    description = "frozen F/T stream (wrench and wrench_seq stop changing)"

    def __init__(self) -> None:
        super().__init__()
        self._frozen: tuple[FloatArray, int] | None = None

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        last = rig.robot.true_observation
        if last is not None:  # the last sample the job read stays the reading
            self._frozen = (last.wrench_world.copy(), last.wrench_seq)
        super().inject(rig, job)

    def _corrupt(self, obs: Observation) -> Observation:
        if self._frozen is None:
            self._frozen = (obs.wrench_world.copy(), obs.wrench_seq - 1)
        wrench, seq = self._frozen
        return replace(obs, wrench_world=wrench.copy(), wrench_seq=seq)


class NanSensor(SensorFault):
    """The F/T stream keeps arriving but carries NaN on every axis (a broken cable, a parser fault)."""

    name = "nan_sensor"
    stop_rules = (Rule.SENSOR_NONFINITE,)
    description = "NaN F/T stream"

    def _corrupt(self, obs: Observation) -> Observation:
        return replace(obs, wrench_world=np.full(6, math.nan))


class SaturatedSensor(SensorFault):
    """The sensor reads its range limit along the probe axis (as a pressing force), the other axes as measured.

    ``range_force_n`` is the FT300's ±300 N; the monitor's saturation limit is 95 % of it."""

    name = "saturated_sensor"
    stop_rules = (Rule.SENSOR_SATURATED,)
    description = "saturating sensor (probe-axis force at the FT300's 300 N range limit)"

    def __init__(self, range_force_n: float = FT300_RANGE_FORCE_N) -> None:
        super().__init__()
        self.range_force_n = range_force_n

    def _corrupt(self, obs: Observation) -> Observation:
        R = obs.R_world_probe
        f_probe = R.T @ obs.wrench_world[:3]
        f_probe[2] = -self.range_force_n  # the surface pushes back along −z of the probe when the probe presses
        wrench = obs.wrench_world.copy()
        wrench[:3] = R @ f_probe
        return replace(obs, wrench_world=wrench)
