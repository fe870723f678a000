"""The ``Robot`` lifecycle (connect / get_observation / send_action / disconnect) and its typed data.

Frames: ``world`` is the robot base frame I of the paper (z up); ``probe`` is the probe-tip frame E, at the
centre of the probe face, z along the probe axis pointing out of the face into the patient, y along the
80 mm aperture (the sweep direction), x across it (the lateral direction of the image).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

from controller.types import FloatArray


@dataclass(frozen=True, slots=True)
class Observation:
    """One reading of the robot's state.

    ``wrench_world`` is the wrench the environment exerts on the probe, taken at the probe tip and
    expressed in world axes, gravity-compensated for the probe's own weight: (6,) [N, N·m].
    ``wrench_seq`` counts F/T samples; an unchanged value means no new sample arrived (a stale sensor).
    """

    time_s: float
    q_rad: FloatArray  # (n,) [rad]
    dq_rad_s: FloatArray  # (n,) [rad/s]
    T_world_probe: FloatArray  # (4, 4) homogeneous transform
    wrench_world: FloatArray  # (6,) [N, N·m]
    wrench_seq: int = 0

    @property
    def p_world_probe_m(self) -> FloatArray:
        """(3,) [m] probe-tip position in world."""
        return self.T_world_probe[:3, 3]

    @property
    def R_world_probe(self) -> FloatArray:
        """(3, 3) probe orientation in world."""
        return self.T_world_probe[:3, :3]

    @property
    def force_world_n(self) -> FloatArray:
        """(3,) [N] contact force on the probe, world axes."""
        return self.wrench_world[:3]

    @property
    def pressing_force_n(self) -> float:
        """[N] how hard the probe presses along its own axis (positive when pressing into the surface)."""
        return float(-self.R_world_probe[:, 2] @ self.wrench_world[:3])


@dataclass(frozen=True, slots=True)
class Action:
    """One control command: the joint torques the QP chose and the joint accelerations it expects.

    Torque-controlled backends (the simulation) apply ``tau_nm``; position-streamed backends (the xArm,
    which takes no torque commands) integrate ``ddq_rad_s2`` into joint targets.
    """

    tau_nm: FloatArray  # (n,) [N·m]
    ddq_rad_s2: FloatArray  # (n,) [rad/s²]


class Robot(abc.ABC):
    """A 6-DoF arm carrying the ultrasound probe and an F/T sensor."""

    dof: int = 6

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the connection (or build the simulated world) and make the robot ready to command."""

    @abc.abstractmethod
    def get_observation(self) -> Observation:
        """Read the current state; never blocks longer than one control period."""

    @abc.abstractmethod
    def send_action(self, action: Action) -> Action:
        """Send the command; return what was actually sent after clipping."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Stop commanding and release the connection; safe to call twice."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool:
        """Whether ``connect`` succeeded and ``disconnect`` has not been called."""

    @property
    @abc.abstractmethod
    def control_period_s(self) -> float:
        """[s] the period at which the robot takes commands: the control loop ticks at it."""

    @property
    def wrench_period_s(self) -> float:
        """[s] the F/T sensor's nominal sample period; by default one sample per control tick. The safety layer
        counts a stale sensor in these periods, so a sensor slower than the loop is not stale between samples."""
        return self.control_period_s

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()
