"""Teach mode for ``SimRobot`` (a ``TeachableRobot``), and recording the simulated expert through it.

``SimTeachSession`` wraps a connected ``SimRobot`` without changing it. Each ``teach_step`` it commands

    τ = h(q, q̇) + J_worldᵀ w_hand

- h = c + g from the pinocchio model: the arm is gravity- (and Coriolis-) compensated, "light to drive";
- w_hand, the guiding hand: a spring–damper from the probe to the guide target in the plane of the probe face
  and in orientation (``HandImpedance``), plus ``press_force_n`` along the probe axis. The probe-axis component
  of the position error is left out, so the contact force is what the hand presses with, not how deep a
  target happens to lie (a person presses with a force, the tissue decides the depth).

``record_sim_demonstration`` lets the simulated expert guide the arm over a back and samples it at 20 Hz with
``DemoRecorder``.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.dynamics import ArmModel
from controller.errors import ConfigError
from controller.impedance.back import BackSurface
from controller.impedance.demonstration import Demonstration, Provenance
from controller.impedance.errors import ImpedanceError
from controller.impedance.expert import SimulatedExpert
from controller.impedance.recorder import DemoRecorder
from controller.robots.base import Action, Observation
from controller.robots.config import ContactSettings, MeshBodySpec, SimConfig
from controller.robots.sim import SimRobot
from controller.tasks.orientation import rotation_error

FloatArray = npt.NDArray[np.float64]

Q_SEED_DOWN_RAD = np.array([0.0, 0.3, -1.2, 0.0, 0.9, 0.0])  # probe pointing down in front of the base


@dataclass(frozen=True)
class HandImpedance:
    """The simulated guiding hand, as accelerations per error of the probe (it is scaled by the arm's inertia).

    A human guiding a tool adapts to its inertia; scaling by the operational-space inertia Λ gives every
    direction the same bandwidth (40 rad/s in translation, 50 rad/s in rotation, ζ = 0.8: a firm grip that
    keeps the probe's roll within a few degrees against the skin's friction), which also keeps the explicit
    1 kHz torque loop stable about the probe axis, where the wrist's inertia is only ~4e-4 kg·m². Along the
    probe's own axis the hand does not hold a position: it presses with the requested force.
    """

    kp_per_s2: float = 1600.0
    kd_per_s: float = 64.0
    rot_kp_per_s2: float = 2500.0
    rot_kd_per_s: float = 80.0


class SimTeachSession:
    """``TeachableRobot`` for a connected ``SimRobot`` and its matching ``ArmModel``."""

    def __init__(self, robot: SimRobot, model: ArmModel, hand: HandImpedance | None = None) -> None:
        self.robot, self.model = robot, model
        self.hand = hand or HandImpedance()
        self._active = False
        self._T_target = np.eye(4)
        self._press_n = 0.0
        self._obs: Observation | None = None

    @property
    def active(self) -> bool:
        return self._active

    def enter_teach_mode(self) -> None:
        self._obs = self.robot.get_observation()
        self._T_target = self._obs.T_world_probe.copy()
        self._press_n = 0.0
        self._active = True

    def set_guide_target(self, T_world_probe: FloatArray, press_force_n: float = 0.0) -> None:
        if not np.all(np.isfinite(T_world_probe)) or not np.isfinite(press_force_n):
            raise ConfigError("guide target and press force must be finite")
        self._T_target = np.asarray(T_world_probe, dtype=np.float64)
        self._press_n = float(press_force_n)

    def _hand_wrench(self, obs: Observation, twist: FloatArray, J: FloatArray, M_inv: FloatArray) -> FloatArray:
        h, R = self.hand, obs.R_world_probe
        axis = R[:, 2]
        error = self._T_target[:3, 3] - obs.p_world_probe_m
        error -= (axis @ error) * axis  # the hand presses with a force along the probe axis, not to a depth
        e_rot = R @ rotation_error(R, self._T_target[:3, :3])
        accel = np.concatenate(
            [h.kp_per_s2 * error - h.kd_per_s * twist[:3], h.rot_kp_per_s2 * e_rot - h.rot_kd_per_s * twist[3:]]
        )
        accel[:3] -= (axis @ accel[:3]) * axis
        Lambda = np.linalg.inv(J @ M_inv @ J.T)  # operational-space inertia at the tip
        wrench = Lambda @ accel
        wrench[:3] += self._press_n * axis
        return wrench

    def teach_step(self) -> Observation:
        if not self._active:
            raise ImpedanceError("teach_step() outside teach mode; call enter_teach_mode() first")
        obs = self._obs if self._obs is not None else self.robot.get_observation()
        dyn = self.model.update(obs.q_rad, obs.dq_rad_s)
        J = dyn.J_world
        wrench = self._hand_wrench(obs, J @ obs.dq_rad_s, J, dyn.M_inv)
        tau = dyn.h + J.T @ wrench
        self.robot.send_action(Action(tau_nm=tau, ddq_rad_s2=np.zeros(self.model.n)))
        self._obs = self.robot.get_observation()
        return self._obs

    def exit_teach_mode(self) -> None:
        self._active = False


@dataclass(frozen=True)
class SimScene:
    """A SimRobot with a back's skin as a static body, the matching model and the patient placement."""

    robot: SimRobot
    model: ArmModel
    T_world_patient: FloatArray
    skin_obj: Path


def write_skin_mesh(back: BackSurface, path: Path, half_width_m: float = 0.05, step_m: float = 0.005) -> Path:
    """The skin of the scanned corridor as an OBJ in frame P [m]: |x − midline| ≤ half width, the whole length.

    A corridor at 5 mm is ~3k triangles, against ~15k for the phantom's whole back at 4 × 5 mm: PyBullet's
    concave-mesh contact costs grow with the triangles near the probe, and teach mode steps at 1 kHz.
    """
    from models.phantom.skin import grid_triangles, write_obj

    ys = np.arange(-0.03, back.length_m + 0.03 + 1e-9, step_m)
    centre = float(np.mean(back.midline_x_m(ys)))
    span = half_width_m + float(np.ptp(back.midline_x_m(ys))) / 2.0
    xs = np.arange(centre - span, centre + span + 1e-9, step_m)
    X, Y = np.meshgrid(xs, ys)
    Z = back.skin_height_m(X, Y)
    vertices = np.column_stack([X.ravel(), Y.ravel(), np.asarray(Z).ravel()])
    write_obj(str(path), vertices, grid_triangles(len(xs), len(ys)), "SonoSpine teach-mode skin corridor, m, frame P")
    return Path(path)


def back_scene(back: BackSurface, T_world_patient: FloatArray, folder: Path | None = None) -> SimScene:
    """Build (not connect) the simulated arm in front of a prone patient with this back.

    The skin's contact stiffness and damping are the phantom's (``contact_stiffness_n_m``) when the back wraps a
    ``models.phantom`` phantom, else 5 kN/m and 150 N·s/m (the phantom's default back, k · 30 ms).
    """
    folder = Path(folder or tempfile.mkdtemp(prefix="sonospine-teach-"))
    obj = write_skin_mesh(back, folder / "skin_corridor.obj")
    phantom = getattr(back, "phantom", None)
    stiffness = float(phantom.contact_stiffness_n_m) if phantom is not None else 5000.0
    damping = float(phantom.contact_damping_n_s_m) if phantom is not None else 150.0
    T = np.asarray(T_world_patient, dtype=np.float64)
    skin = MeshBodySpec(
        name="skin",
        obj_path=str(obj),
        T_world_body=tuple(tuple(float(v) for v in row) for row in T),
        contact=ContactSettings(stiffness_n_m=stiffness, damping_n_s_m=damping),
    )
    robot = SimRobot(SimConfig(bodies=(skin,)))
    return SimScene(robot=robot, model=ArmModel(), T_world_patient=T, skin_obj=obj)


def record_sim_demonstration(
    session: SimTeachSession,
    expert: SimulatedExpert,
    m: int,
    phantom_name: str,
    settle_s: float = 0.5,
) -> Demonstration:
    """Demonstration m of ``expert``: start at its first pose, settle pressing, then follow its hand at 20 Hz."""
    T_start, press_n = expert.guide(m, 0.0)
    ik = session.model.inverse_kinematics(T_start, Q_SEED_DOWN_RAD)
    if not ik.converged:
        raise ImpedanceError(f"the expert's start pose is out of reach (IK residual {ik.position_error_m:.3g} m)")
    session.robot.reset_joint_state(ik.q_rad)
    session.enter_teach_mode()
    dt = session.robot.config.dt_s
    for k in range(round(settle_s / dt)):
        session.set_guide_target(T_start, press_n * min(1.0, k * dt / (0.6 * settle_s)))
        session.teach_step()
    recorder = DemoRecorder(model=session.model)
    n_ticks = round(expert.duration_s(m) / dt)
    targets, forces = expert.guide_trajectory(m, np.arange(n_ticks + 1, dtype=np.float64) * dt)
    t0 = session.robot.time_s
    for k in range(n_ticks + 1):
        session.set_guide_target(targets[k], float(forces[k]))
        obs = session.teach_step() if k else session.robot.get_observation()
        recorder.observe(_shift_time(obs, -t0))
    session.exit_teach_mode()
    provenance = Provenance(
        source="sim-expert",
        robot="sim:xarm6-teach",
        phantom=phantom_name,
        operator="simulated expert",
        seed=expert.seed,
    )
    return recorder.finish(f"demo-{m:03d}", provenance)


def _shift_time(obs: Observation, offset_s: float) -> Observation:
    from dataclasses import replace

    return replace(obs, time_s=obs.time_s + offset_s)
