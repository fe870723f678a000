"""``SimRobot``: the xArm 6 in PyBullet, torque-controlled at the physics rate, with an F/T sensor at the probe.

The plant loads the same corrected URDF as the pinocchio model (``controller.dynamics``), with inertias taken from
the file, joint damping/friction zero and PyBullet's default link damping switched off, so that plant and model
agree to numerical precision (see tests/controller/robots/sim/test_agreement.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import numpy.typing as npt
import pybullet as pb

from controller.errors import ConfigError, ModelError, RobotError, RobotNotConnected
from controller.robots.assets import XARM6_PROBE_URDF
from controller.robots.base import Action, Observation, Robot
from controller.robots.config import BoardSpec, BodySpec, ContactSettings, MeshBodySpec, SimConfig, SoftSkinSpec
from controller.robots.sim.ft_sensor import ProbeInertial, contact_wrench_world, pose_from_position_quaternion
from controller.robots.sim.soft_contact import HeightField, SoftContactWrench, SoftSkinContact, face_samples
from controller.types import FloatArray

ARM_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
SENSOR_JOINT = "ft_sensor_joint"
PROBE_LINK = "probe"
TIP_LINK = "probe_tip"


@dataclass(frozen=True)
class ContactReading:
    """The independent witness of the contact: PyBullet's contact points between the probe and a body."""

    normal_force_n: float  # sum of the contact points' normal forces
    points: int
    friction_force_world_n: FloatArray  # (3,) sum of the lateral friction forces on the probe


class SimRobot(Robot):
    def __init__(self, config: SimConfig | None = None, urdf_path: Path = XARM6_PROBE_URDF) -> None:
        self.config = config or SimConfig()
        if self.config.dt_s <= 0 or self.config.dt_s > 0.01:
            raise ConfigError(f"sim.dt_s={self.config.dt_s} s is not allowed; use 0 < dt_s <= 0.01 s")
        self.urdf_path = urdf_path
        self._client: int | None = None
        self.body_ids: dict[str, int] = {}
        self._soft_skins: dict[str, SoftSkinContact] = {}
        self.soft_readings: dict[str, SoftContactWrench] = {}
        self._time_s = 0.0
        self._seq = 0
        self._gravity = np.array([0.0, 0.0, -self.config.gravity_m_s2])
        self._tip_pose = np.eye(4)
        self._tip_state: tuple[object, ...] | None = None  # getLinkState of the tip for the current state, or None
        self._sensor_valid = False

    # --- lifecycle -------------------------------------------------------------------------------------------

    def connect(self) -> None:
        if self._client is not None:
            return
        self._client = pb.connect(pb.GUI if self.config.gui else pb.DIRECT)
        c = self._client
        pb.setGravity(*self._gravity, physicsClientId=c)  # before any inverse-dynamics call
        pb.setTimeStep(self.config.dt_s, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            numSolverIterations=self.config.solver_iterations,
            solverResidualThreshold=self.config.solver_residual_threshold,
            physicsClientId=c,
        )
        self.robot_id = pb.loadURDF(
            str(self.urdf_path),
            basePosition=self.config.base_xyz_m,
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        self._index_joints()
        for link in range(-1, pb.getNumJoints(self.robot_id, physicsClientId=c)):
            pb.changeDynamics(self.robot_id, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        pb.changeDynamics(self.robot_id, self.probe_link, lateralFriction=1.0, physicsClientId=c)
        # The default velocity motors would fight the torque commands.
        pb.setJointMotorControlArray(
            self.robot_id, self.arm_joints, pb.VELOCITY_CONTROL, forces=[0.0] * self.dof, physicsClientId=c
        )
        pb.enableJointForceTorqueSensor(self.robot_id, self.sensor_joint, True, physicsClientId=c)
        dynamics = pb.getDynamicsInfo(self.robot_id, self.probe_link, physicsClientId=c)
        com_in_probe = np.asarray(dynamics[3])
        # A child joint's parentFramePos is relative to the parent's centre of mass, not its link frame.
        tip_from_com = np.asarray(pb.getJointInfo(self.robot_id, self.tip_link, physicsClientId=c)[14])
        self.probe_inertial = ProbeInertial(
            mass_kg=float(dynamics[0]), com_in_probe_m=com_in_probe, tip_in_probe_m=com_in_probe + tip_from_com
        )
        self._tau_limit = np.array([pb.getJointInfo(self.robot_id, j, physicsClientId=c)[10] for j in self.arm_joints])
        _clip_torques(np.zeros(self.dof), self._tau_limit, np.empty(self.dof))  # compiled now, not in the first tick
        for body in self.config.bodies:
            self.add_body(body)
        self.reset_joint_state(np.asarray(self.config.q_initial_rad, dtype=float))
        self.warm_up_contacts()

    def disconnect(self) -> None:
        if self._client is not None:
            pb.disconnect(physicsClientId=self._client)
            self._client = None
            self.body_ids.clear()
            self._soft_skins.clear()
            self.soft_readings.clear()

    @property
    def is_connected(self) -> bool:
        return self._client is not None

    @property
    def control_period_s(self) -> float:
        return self.config.dt_s

    # --- Robot interface -------------------------------------------------------------------------------------

    def get_observation(self) -> Observation:
        c = self._require_client()
        # The arm's joints and, last, the sensor joint (its reaction is the F/T reading) in one call.
        states = pb.getJointStates(self.robot_id, self._read_joints, physicsClientId=c)
        q = np.array([s[0] for s in states[: self.dof]])
        dq = np.array([s[1] for s in states[: self.dof]])
        # With its velocity: the soft contacts of the coming step need it for this same state (_apply_soft_contacts).
        tip = pb.getLinkState(
            self.robot_id, self.tip_link, computeLinkVelocity=1, computeForwardKinematics=True, physicsClientId=c
        )
        self._tip_state = tip
        T = np.empty((4, 4))
        pose_from_position_quaternion(np.asarray(tip[4]), np.asarray(tip[5]), T)
        wrench = np.zeros(6)
        if self._sensor_valid:
            reaction = np.asarray(states[self.dof][2])
            contact_wrench_world(reaction, T, self.probe_inertial, self._gravity, wrench)
        return Observation(
            time_s=self._time_s, q_rad=q, dq_rad_s=dq, T_world_probe=T, wrench_world=wrench, wrench_seq=self._seq
        )

    def send_action(self, action: Action) -> Action:
        """Apply the joint torques (clipped to the URDF's effort limits) and advance the physics one step."""
        c = self._require_client()
        tau = np.empty(self.dof)
        if not _clip_torques(np.asarray(action.tau_nm, dtype=float), self._tau_limit, tau):
            raise RobotError(f"refusing a non-finite torque command {action.tau_nm}")
        pb.setJointMotorControlArray(
            self.robot_id, self.arm_joints, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c
        )
        if self._soft_skins:
            self._apply_soft_contacts(c)
        pb.stepSimulation(physicsClientId=c)
        self._tip_state = None
        self._sensor_valid = True
        self._time_s += self.config.dt_s
        self._seq += 1
        return Action(tau_nm=tau, ddq_rad_s2=action.ddq_rad_s2)

    # --- simulation-only ------------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self._time_s

    @property
    def client_id(self) -> int:
        return self._require_client()

    def reset_joint_state(self, q_rad: FloatArray, dq_rad_s: FloatArray | None = None) -> None:
        """Teleport the arm (set-up only: it bypasses the dynamics)."""
        c = self._require_client()
        # The joint reaction PyBullet reports belongs to the last step; after a teleport there is none yet, so the
        # F/T sensor reads zero (and its sample counter does not advance) until the next step.
        self._sensor_valid = False
        self._tip_state = None
        dq = np.zeros(self.dof) if dq_rad_s is None else dq_rad_s
        for joint, qi, dqi in zip(self.arm_joints, q_rad, dq, strict=True):
            pb.resetJointState(self.robot_id, joint, float(qi), float(dqi), physicsClientId=c)

    def add_body(self, spec: BodySpec) -> int:
        """Add a static touched body (board or mesh) with compliant contact; returns its PyBullet id."""
        c = self._require_client()
        if spec.name in self.body_ids:
            raise ConfigError(f"a body named {spec.name!r} already exists; body names must be unique")
        if isinstance(spec, BoardSpec):
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=spec.half_extents_m, physicsClientId=c)
            visual = pb.createVisualShape(
                pb.GEOM_BOX, halfExtents=spec.half_extents_m, rgbaColor=(0.8, 0.7, 0.5, 1), physicsClientId=c
            )
            position = (spec.face_x_m + spec.half_extents_m[0], 0.0, spec.center_z_m)
            body = pb.createMultiBody(0.0, shape, visual, basePosition=position, physicsClientId=c)
        elif isinstance(spec, SoftSkinSpec):
            return self._add_soft_skin(spec)
        elif isinstance(spec, MeshBodySpec):
            T = np.asarray(spec.T_world_body, dtype=float)
            shape = pb.createCollisionShape(
                pb.GEOM_MESH, fileName=spec.obj_path, flags=pb.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=c
            )
            quat = _quaternion_xyzw(T[:3, :3])
            body = pb.createMultiBody(0.0, shape, -1, basePosition=T[:3, 3], baseOrientation=quat, physicsClientId=c)
        else:  # pragma: no cover - the union is closed
            raise ConfigError(f"unknown body spec {spec!r}")
        self._set_contact(body, spec.contact)
        self.body_ids[spec.name] = body
        return body

    def contact_reading(self, body_name: str) -> ContactReading:
        """Sum PyBullet's contact points between the probe and the named body (the force witness).

        For a soft skin it is the soft contact's own sum of normal forces at the last step."""
        c = self._require_client()
        if body_name in self._soft_skins:
            reading = self.soft_readings.get(body_name)
            if reading is None:
                return ContactReading(0.0, 0, np.zeros(3))
            return ContactReading(reading.normal_force_n, reading.points_in_contact, reading.force_world_n.copy())
        points = pb.getContactPoints(self.robot_id, self.body_ids[body_name], self.probe_link, -1, physicsClientId=c)
        friction = np.zeros(3)
        normal = 0.0
        for point in points:
            normal += point[9]
            # Lateral friction forces act on the probe (body A) along the reported directions.
            friction += point[10] * np.asarray(point[11]) + point[12] * np.asarray(point[13])
        return ContactReading(normal_force_n=normal, points=len(points), friction_force_world_n=friction)

    def add_marker(
        self, position_m: FloatArray, half_extents_m: FloatArray, rgba: tuple[float, float, float, float]
    ) -> int:
        """A visual-only box (no collision): start points, reference paths in snapshots and the GUI."""
        c = self._require_client()
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(half_extents_m), rgbaColor=rgba, physicsClientId=c)
        return int(pb.createMultiBody(0.0, -1, visual, basePosition=list(position_m), physicsClientId=c))

    def render_rgb(
        self,
        eye_m: tuple[float, float, float],
        target_m: tuple[float, float, float],
        width_px: int = 640,
        height_px: int = 480,
        fov_deg: float = 45.0,
    ) -> npt.NDArray[np.uint8]:
        """(height, width, 3) RGB snapshot with PyBullet's CPU renderer (works headless, no GPU)."""
        c = self._require_client()
        view = pb.computeViewMatrix(eye_m, target_m, (0.0, 0.0, 1.0), physicsClientId=c)
        projection = pb.computeProjectionMatrixFOV(fov_deg, width_px / height_px, 0.05, 10.0, physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(
            width_px, height_px, view, projection, renderer=pb.ER_TINY_RENDERER, physicsClientId=c
        )
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height_px, width_px, 4))[:, :, :3].copy()

    # --- internals ----------------------------------------------------------------------------------------

    def _add_soft_skin(self, spec: SoftSkinSpec) -> int:
        c = self._require_client()
        T = np.asarray(spec.T_world_body, dtype=float)
        field = HeightField.load(Path(spec.heightfield_path))
        extents = pb.getCollisionShapeData(self.robot_id, self.probe_link, physicsClientId=c)[0][3]  # box: full size
        samples = face_samples(float(extents[0]), float(extents[1]))
        self._soft_skins[spec.name] = SoftSkinContact(
            field,
            T,
            spec.contact.stiffness_n_m,
            spec.contact.damping_n_s_m,
            spec.contact.friction,
            samples,
            spec.motion,
        )
        body = -1
        if spec.visual_obj_path is not None:
            visual = pb.createVisualShape(
                pb.GEOM_MESH, fileName=spec.visual_obj_path, rgbaColor=(0.93, 0.78, 0.68, 1), physicsClientId=c
            )
            body = pb.createMultiBody(
                0.0, -1, visual, basePosition=T[:3, 3], baseOrientation=_quaternion_xyzw(T[:3, :3]), physicsClientId=c
            )
        self.body_ids[spec.name] = body
        return body

    def warm_up_contacts(self) -> None:
        """Evaluate each soft contact once (compiles its kernel before the control loop needs it); applies nothing."""
        for skin in self._soft_skins.values():
            skin.wrench(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))

    def _apply_soft_contacts(self, c: int) -> None:
        # The state has not changed since get_observation (if it was called since the last step): reuse its reading.
        tip = self._tip_state
        if tip is None:
            tip = pb.getLinkState(
                self.robot_id, self.tip_link, computeLinkVelocity=1, computeForwardKinematics=True, physicsClientId=c
            )
        T = self._tip_pose
        pose_from_position_quaternion(np.asarray(tip[4]), np.asarray(tip[5]), T)
        p, R = T[:3, 3], T[:3, :3]
        # The tip link is rigid with its COM frame (massless), so its reported velocity is the tip's.
        v, w = np.asarray(tip[6]), np.asarray(tip[7])
        for name, skin in self._soft_skins.items():
            wrench = skin.wrench(R, p, v, w, self._time_s)  # the skin where it is at this step (sim clock)
            self.soft_readings[name] = wrench
            if wrench.points_in_contact:
                # Lists: PyBullet reads them faster than arrays (a few µs a call at 1 kHz).
                pb.applyExternalForce(
                    self.robot_id,
                    self.probe_link,
                    wrench.force_world_n.tolist(),
                    tip[4],
                    pb.WORLD_FRAME,
                    physicsClientId=c,
                )
                pb.applyExternalTorque(
                    self.robot_id,
                    self.probe_link,
                    wrench.moment_tip_world_nm.tolist(),
                    pb.WORLD_FRAME,
                    physicsClientId=c,
                )

    def _require_client(self) -> int:
        if self._client is None:
            raise RobotNotConnected("SimRobot is not connected; call connect() first")
        return self._client

    def _index_joints(self) -> None:
        c = self._require_client()
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        for j in range(pb.getNumJoints(self.robot_id, physicsClientId=c)):
            info = pb.getJointInfo(self.robot_id, j, physicsClientId=c)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        missing = [name for name in (*ARM_JOINTS, SENSOR_JOINT) if name not in joints]
        missing += [name for name in (PROBE_LINK, TIP_LINK) if name not in links]
        if missing:
            raise ModelError(
                f"URDF {self.urdf_path} lacks {', '.join(missing)}; the simulation needs joints {ARM_JOINTS}, "
                f"the sensor joint {SENSOR_JOINT!r} and links {PROBE_LINK!r}, {TIP_LINK!r}"
            )
        self.arm_joints = [joints[name] for name in ARM_JOINTS]
        self.sensor_joint = joints[SENSOR_JOINT]
        self._read_joints = [*self.arm_joints, self.sensor_joint]
        self.probe_link = links[PROBE_LINK]
        self.tip_link = links[TIP_LINK]

    def _set_contact(self, body: int, contact: ContactSettings) -> None:
        pb.changeDynamics(
            body,
            -1,
            lateralFriction=contact.friction,
            contactStiffness=contact.stiffness_n_m,
            contactDamping=contact.damping_n_s_m,
            physicsClientId=self._require_client(),
        )


@numba.njit(cache=True)
def _clip_torques(tau: FloatArray, limit: FloatArray, out: FloatArray) -> bool:
    """out = tau clipped to ±limit (as np.clip: a NaN stays NaN); False if any result is not finite."""
    finite = True
    for i in range(tau.shape[0]):
        v = tau[i]
        if v > limit[i]:
            v = limit[i]
        elif v < -limit[i]:
            v = -limit[i]
        out[i] = v
        if not np.isfinite(v):
            finite = False
    return finite


def _quaternion_xyzw(R: FloatArray) -> tuple[float, float, float, float]:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return float(x), float(y), float(z), float(w)
