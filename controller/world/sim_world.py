"""``SimWorld``: the simulated xArm 6 with a phantom patient on its table, and the world's own truth.

The arm starts parked above the patient's lower back (as a technician leaves a real arm before a scan); the scan
job moves it from there. The world's truth — where the probe really is and how hard it really presses — is what
the simulated scanner images; the system only ever sees the robot's sensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb

from controller.dynamics import ArmModel
from controller.robots.config import ContactSettings, SimConfig, SoftSkinSpec
from controller.robots.sim import SimRobot
from controller.types import FloatArray
from controller.world.config import WorldConfig, WorldError

# Elbow up, probe down, in front of the base: the seed of the park pose's inverse kinematics.
Q_SEED_DOWN_RAD = np.array([0.48, 0.2, -0.94, 0.0, 0.74, -2.66])
R_WORLD_PROBE_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # z down, y cranial


@dataclass(frozen=True)
class ProbeTruth:
    """Where the probe really is, and how hard the skin really pushes on it (not the F/T sensor's reading)."""

    time_s: float
    T_world_probe: FloatArray  # (4, 4)
    pressing_force_n: float


class SimWorld:
    def __init__(self, config: WorldConfig) -> None:
        from models.errors import ModelsError
        from models.phantom import load_phantom

        self.config = config
        try:
            self.phantom: Any = load_phantom(Path(config.phantom_dir))
        except (ModelsError, OSError, ValueError) as error:
            raise WorldError(f"phantom_dir={config.phantom_dir}: {error}") from error
        self.T_world_patient = np.eye(4)
        self.T_world_patient[:3, 3] = config.patient_origin_world_m
        self.q_park_rad = self._park_configuration()
        skin = SoftSkinSpec(
            name="skin",
            heightfield_path=str(Path(config.phantom_dir) / "skin_heightfield.npz"),
            T_world_body=tuple(tuple(float(v) for v in row) for row in self.T_world_patient),
            contact=ContactSettings(
                self.phantom.contact_stiffness_n_m, self.phantom.contact_damping_n_s_m, config.skin_friction_mu
            ),
            visual_obj_path=str(Path(config.phantom_dir) / "skin.obj"),
            motion=self.phantom.motion,  # breathing, sway, a sudden movement: felt by the probe
        )
        self.robot = SimRobot(SimConfig(bodies=(skin,), q_initial_rad=tuple(float(q) for q in self.q_park_rad)))

    @property
    def truth(self) -> Any:
        """The phantom's ground truth (``models.phantom.Truth``): for evaluation, never for a decision."""
        return self.phantom.truth

    def T_world_patient_at(self, t_s: float) -> FloatArray:
        """Where the (moving) patient's body is at world time ``t_s``: ``T_world_patient @ T_patient_moved(t)``."""
        return np.asarray(self.T_world_patient @ self.phantom.motion.T_patient_moved(t_s))

    def patient_point_world_m(self, x_mm: float, y_mm: float, on_skin: bool = True) -> FloatArray:
        """A point of the patient frame P [mm] (on the skin above it when ``on_skin``) in the world [m]."""
        z_m = float(np.asarray(self.phantom.skin_height_m(x_mm / 1e3, y_mm / 1e3)).reshape(-1)[0]) if on_skin else 0.0
        return self.T_world_patient[:3, :3] @ np.array([x_mm / 1e3, y_mm / 1e3, z_m]) + self.T_world_patient[:3, 3]

    def probe_truth(self) -> ProbeTruth:
        """The probe tip's pose and the skin's push on it now, straight from the physics."""
        robot = self.robot
        tip = pb.getLinkState(
            robot.robot_id, robot.tip_link, computeForwardKinematics=True, physicsClientId=robot.client_id
        )
        T = np.eye(4)
        T[:3, :3] = np.asarray(pb.getMatrixFromQuaternion(tip[5])).reshape(3, 3)
        T[:3, 3] = tip[4]
        return ProbeTruth(robot.time_s, T, float(robot.contact_reading("skin").normal_force_n))

    def _park_configuration(self) -> FloatArray:
        """The arm's starting configuration: probe pointing down, ``park_height_m`` above the lumbar back."""
        c = self.config
        above = self.patient_point_world_m(0.0, 40.0) + np.array([0.0, 0.0, c.park_height_m])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_WORLD_PROBE_DOWN, above
        ik = ArmModel().inverse_kinematics(T, Q_SEED_DOWN_RAD)
        if not ik.converged:
            raise WorldError(f"the park pose {above.round(3).tolist()} m is out of the arm's reach")
        return ik.q_rad
