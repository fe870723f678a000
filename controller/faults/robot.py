"""``FaultyRobot``: the scan's robot behind the ``Robot`` interface, with room for faults on both sides of the tick
and the simulator's own account of the contact (the witness, independent of the F/T sensor)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from controller.robots.base import Action, Observation, Robot
from controller.types import FloatArray

if TYPE_CHECKING:
    from controller.faults.force import RampingPush
    from controller.faults.sensor import SensorFault


class FaultyRobot(Robot):
    """The scan's ``SimRobot`` behind the ``Robot`` interface, with room for faults on both sides of the tick.

    ``true_observation`` is the uncorrupted reading of the current tick. ``witness_wrench_world`` is the wrench
    (6,) [N, N·m] the simulated world exerted on the probe during the last physics step, at the tip, world axes,
    summed from the simulator's own contact models (soft skin, rigid obstacles) and the applied pushes, not read
    from the F/T sensor; ``witness_skin_force_world_n`` (3,) [N] is the skin's part of it, the force on the patient.
    The simulator itself is ``inner`` (faults that act on the world, a push or an obstacle, use it).
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.sensor_faults: list[SensorFault] = []
        self.pushes: list[RampingPush] = []
        self.obstacle_ids: list[int] = []
        self.true_observation: Observation | None = None
        self.witness_wrench_world = np.zeros(6)
        self.witness_skin_force_world_n = np.zeros(3)
        self._push_applied_n = np.zeros(3)

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return bool(self.inner.is_connected)

    @property
    def control_period_s(self) -> float:
        return float(self.inner.control_period_s)

    @property
    def wrench_period_s(self) -> float:
        return float(self.inner.wrench_period_s)

    def get_observation(self) -> Observation:
        obs: Observation = self.inner.get_observation()
        self.true_observation = obs
        self._witness(obs.p_world_probe_m)
        for fault in self.sensor_faults:
            obs = fault.corrupt(obs)
        return obs

    def send_action(self, action: Action) -> Action:
        applied = np.zeros(3)
        for push in self.pushes:
            applied += push.apply(self.inner, self.true_observation)
        self._push_applied_n = applied
        sent: Action = self.inner.send_action(action)
        return sent

    @property
    def time_s(self) -> float:
        """The simulator's clock (the witness needs the simulated world; so does fault injection)."""
        return float(self.inner.time_s)

    def _witness(self, p_tip_m: FloatArray) -> None:
        import pybullet as pb

        inner = self.inner
        wrench = np.zeros(6)
        wrench[:3] = self._push_applied_n  # applied at the tip: no moment about it
        skin = np.zeros(3)
        for reading in inner.soft_readings.values():
            skin += reading.force_world_n
            wrench[3:] += reading.moment_tip_world_nm
        wrench[:3] += skin
        for body in self.obstacle_ids:
            points = pb.getContactPoints(inner.robot_id, body, inner.probe_link, -1, physicsClientId=inner.client_id)
            for p in points:
                # On body A (the probe): the normal force along contactNormalOnB, friction along the reported axes.
                f = p[9] * np.asarray(p[7]) + p[10] * np.asarray(p[11]) + p[12] * np.asarray(p[13])
                wrench[:3] += f
                wrench[3:] += np.cross(np.asarray(p[5]) - p_tip_m, f)
        self.witness_wrench_world = wrench
        self.witness_skin_force_world_n = skin
