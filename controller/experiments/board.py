"""The paper's simulation (Section IV-A): slide the probe up a board while tracking a contact-force reference.

Geometry. The paper's R_d = [[0 0 -1]ᵀ [0 1 0]ᵀ [1 0 0]ᵀ] points the probe axis z_E along world +x, the start
point is [0.6, 0, 0.6] m and the probe slides along +z: the board's face is therefore the plane x = 0.6 m with
its normal along world x (the text's "x–z plane" cannot hold a probe pointing along x). From a base at the
origin the xArm 6 cannot follow z = 0.6 -> 0.9 m with this orientation (inverse kinematics fails above
z ≈ 0.85 m), so the robot stands on a 0.4 m pedestal: the base is at world (0, 0, 0.4) and the paper's world
coordinates are kept verbatim (in the base frame the slide is z = 0.2 -> 0.5 m, away from the wrist
singularity the lower branch meets near 0.64 m).

Timeline. A 0.5 s settling phase (t < 0) brings the probe from touching to the initial reference force while
holding the start point; the 6 s slide at 0.05 m/s follows. Metrics skip the first 0.5 s of the slide (the
static-to-kinetic friction transient).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.control import ControllerConfig, ForceMotionController, QpFailurePolicy
from controller.dynamics import ArmModel
from controller.errors import ConfigError, QpError, UnknownChoice
from controller.experiments.force_reference import ForceReference, make_force_reference
from controller.qp.contact import ContactModel
from controller.robots.config import BoardSpec, ContactSettings, SimConfig
from controller.robots.sim import SimRobot
from controller.tasks import References
from controller.types import FloatArray

R_DESIRED = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # columns: x_E, y_E, z_E of the paper
Q_SEED_RAD = np.array([0.0, -0.12, -0.85, 0.0, -0.61, -3.14])  # elbow-up branch used by the IK
CONTACT_MODELS = ("normal", "face")
MAX_SLIDE_M = 0.41  # the paper slides 0.3 m; the board ends 0.45 m above the start, less the probe face's half length


@dataclass(frozen=True)
class BoardConfig:
    reference: str = "sine"
    force_n: float | None = None  # overrides the step level / the sine's offset
    friction_mu: float = 0.1
    duration_s: float = 6.0
    speed_m_s: float = 0.05
    start_m: tuple[float, float, float] = (0.6, 0.0, 0.6)
    base_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.4)
    settle_s: float = 0.5
    metrics_skip_s: float = 0.5
    dt_s: float = 1e-3
    contact_stiffness_n_m: float = 1.0e5
    contact_damping_n_s_m: float = 1.0e3
    contact_model: Literal["normal", "face"] = "normal"
    force_ceiling_n: float = 25.0
    snapshots: bool = False  # render the scene at the start and the end of the slide (for the figure)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        if self.contact_model not in CONTACT_MODELS:
            raise UnknownChoice("contact_model", self.contact_model, allowed=CONTACT_MODELS)
        if self.force_ceiling_n > self.controller.force_max_n:
            raise ConfigError(
                f"force_ceiling_n={self.force_ceiling_n} N is above the controller's force_max_n="
                f"{self.controller.force_max_n} N"
            )
        if not 0 < self.speed_m_s <= 0.1:
            raise ConfigError(f"speed_m_s={self.speed_m_s} is not allowed; use 0 < speed <= 0.1 m/s")
        if self.speed_m_s * self.duration_s > MAX_SLIDE_M + 1e-9:
            raise ConfigError(
                f"a slide of {self.speed_m_s} m/s for {self.duration_s} s ({self.speed_m_s * self.duration_s:.2f} m) "
                f"is not allowed; at most {MAX_SLIDE_M} m stays on the board and within the arm's reach"
            )
        if self.duration_s <= self.metrics_skip_s:
            raise ConfigError(f"duration_s={self.duration_s} must exceed metrics_skip_s={self.metrics_skip_s}")
        make_force_reference(self.reference, self.force_n).validate(self.duration_s, self.force_ceiling_n)


@dataclass(frozen=True)
class BoardTick:
    """One control tick of the board run (experiment time; negative while settling)."""

    time_s: float
    phase: str  # "settle" | "slide" | "done"
    p_world_m: FloatArray
    p_ref_m: FloatArray
    force_ref_n: float
    force_ft_n: float
    force_contact_n: float
    force_command_n: float
    orientation_error_deg: float
    solve_time_us: float
    qp_ok: bool
    done: bool


@dataclass
class BoardTrace:
    time_s: list[float] = field(default_factory=list)
    p_world_m: list[FloatArray] = field(default_factory=list)
    p_ref_m: list[FloatArray] = field(default_factory=list)
    force_ref_n: list[float] = field(default_factory=list)
    force_ft_n: list[float] = field(default_factory=list)
    force_contact_n: list[float] = field(default_factory=list)
    orientation_error_deg: list[float] = field(default_factory=list)
    solve_time_us: list[float] = field(default_factory=list)

    def append(self, tick: BoardTick) -> None:
        self.time_s.append(tick.time_s)
        self.p_world_m.append(tick.p_world_m)
        self.p_ref_m.append(tick.p_ref_m)
        self.force_ref_n.append(tick.force_ref_n)
        self.force_ft_n.append(tick.force_ft_n)
        self.force_contact_n.append(tick.force_contact_n)
        self.orientation_error_deg.append(tick.orientation_error_deg)
        self.solve_time_us.append(tick.solve_time_us)

    def arrays(self) -> dict[str, FloatArray]:
        return {k: np.asarray(v) for k, v in asdict(self).items()}


class BoardExperiment:
    """start() / step() / request_stop() / result(): drivable tick by tick by a worker or run() in one go."""

    def __init__(self, config: BoardConfig | None = None) -> None:
        self.config = config or BoardConfig()
        self.reference: ForceReference = make_force_reference(self.config.reference, self.config.force_n)
        self.dt_s = self.config.dt_s
        self.trace = BoardTrace()
        self.qp_failures = 0
        self.snapshots: dict[str, npt.NDArray[np.uint8]] = {}
        self.stop_reason: str | None = None
        self._started = False
        self._done = False

    # --- lifecycle ----------------------------------------------------------------------------------------

    def start(self) -> None:
        c = self.config
        board = BoardSpec(
            face_x_m=c.start_m[0],
            half_extents_m=(0.02, 0.15, 0.3),
            center_z_m=c.start_m[2] + 0.15,
            contact=ContactSettings(c.contact_stiffness_n_m, c.contact_damping_n_s_m, c.friction_mu),
        )
        self.robot = SimRobot(SimConfig(dt_s=c.dt_s, base_xyz_m=c.base_xyz_m, bodies=(board,)))
        self.model = ArmModel(base_xyz_m=c.base_xyz_m)
        contact = ContactModel.face(c.friction_mu) if c.contact_model == "face" else ContactModel.normal(c.friction_mu)
        self.controller = ForceMotionController(self.model, contact, c.controller)
        self.failure_policy = QpFailurePolicy()
        T_start = np.eye(4)
        T_start[:3, :3] = R_DESIRED
        T_start[:3, 3] = c.start_m
        ik = self.model.inverse_kinematics(T_start, Q_SEED_RAD)
        if not ik.converged:
            raise ConfigError(
                f"start point {c.start_m} is not reachable with R_d (IK residual {ik.position_error_m} m)"
            )
        self.q_start = ik.q_rad
        self.robot.connect()
        self.robot.reset_joint_state(self.q_start)
        self._refs = References(q_rad=self.q_start.copy(), R=R_DESIRED.copy(), force_n=np.zeros(contact.n_c))
        self._p_start = np.asarray(c.start_m, dtype=float)
        self._force_last = np.zeros(contact.n_c)
        if c.snapshots:
            self._add_markers()
        self._started = True

    @property
    def time_s(self) -> float:
        """Experiment time: negative while settling, 0 at the start of the slide."""
        return self.robot.time_s - self.config.settle_s

    @property
    def done(self) -> bool:
        return self._done

    def request_stop(self, reason: str) -> None:
        """End the run at the next tick (the board has no retract: the arm is simply held)."""
        self.stop_reason = reason
        self._done = True

    def step(self) -> BoardTick:
        if not self._started:
            raise ConfigError("BoardExperiment.step() before start()")
        t = self.time_s
        obs = self.robot.get_observation()
        ref = self._references_at(t)
        witness = self.robot.contact_reading("board").normal_force_n
        try:
            out = self.controller.step(obs, ref, self.dt_s)
            self.failure_policy.on_success()
            action, solve_us, qp_ok = out.action, out.solution.solve_time_us, True
            self._force_last = out.force_command
        except QpError as error:
            self.qp_failures += 1
            decision = self.failure_policy.on_failure(
                error, self.model, obs.q_rad, obs.dq_rad_s, self.controller.contact, self._force_last
            )
            action, solve_us, qp_ok = decision.action, float("nan"), False
            if decision.stop:
                self.request_stop(decision.reason)
        if self.config.snapshots and abs(t) < 0.5 * self.dt_s:
            self.snapshots["start of the slide"] = self._render()
        self.robot.send_action(action)
        if t >= self.config.duration_s - 0.5 * self.dt_s:
            self._done = True
            if self.config.snapshots:
                self.snapshots["end"] = self._render()
        tick = BoardTick(
            time_s=t,
            phase="settle" if t < 0 else ("done" if self._done else "slide"),
            p_world_m=obs.p_world_probe_m.copy(),
            p_ref_m=ref.p_m.copy(),
            force_ref_n=float(ref.force_n[0]),
            force_ft_n=obs.pressing_force_n,
            force_contact_n=witness,
            force_command_n=float(self._force_last[0]) if self._force_last.size else 0.0,
            orientation_error_deg=_angle_deg(obs.R_world_probe, ref.R),
            solve_time_us=solve_us,
            qp_ok=qp_ok,
            done=self._done,
        )
        self.trace.append(tick)
        return tick

    def run(self, on_tick: Callable[[BoardTick], None] | None = None) -> dict[str, float | int | str | bool]:
        if not self._started:
            self.start()
        try:
            while not self._done:
                tick = self.step()
                if on_tick is not None:
                    on_tick(tick)
        finally:
            self.close()
        return self.result()

    def close(self) -> None:
        if self._started:
            self.robot.disconnect()

    @property
    def total_ticks(self) -> int:
        return round((self.config.settle_s + self.config.duration_s) / self.dt_s) + 1

    def _add_markers(self) -> None:
        start, length = self._p_start, self.config.speed_m_s * self.config.duration_s
        face = self.config.start_m[0] - 0.002  # just in front of the board
        self.robot.add_marker(np.array([face, start[1], start[2]]), np.array([0.002, 0.012, 0.012]), (0.1, 0.8, 0.1, 1))
        self.robot.add_marker(
            np.array([face, start[1], start[2] + length / 2]), np.array([0.001, 0.003, length / 2]), (0.9, 0.1, 0.1, 1)
        )
        base = np.asarray(self.config.base_xyz_m)
        if base[2] > 0:  # the pedestal the robot stands on
            self.robot.add_marker(
                np.array([base[0], base[1], base[2] / 2]), np.array([0.09, 0.09, base[2] / 2]), (0.55, 0.55, 0.6, 1)
            )

    def _render(self) -> npt.NDArray[np.uint8]:
        return self.robot.render_rgb(
            eye_m=(-0.05, -1.25, 1.0), target_m=(0.42, 0.0, 0.66), width_px=560, height_px=420, fov_deg=38.0
        )

    # --- references and metrics ---------------------------------------------------------------------------

    def _references_at(self, t_s: float) -> References:
        c, r = self.config, self._refs
        if t_s < 0:
            # Settling: hold the start point and ramp the force in over the first 60 % of the phase.
            s = min(1.0, (t_s + c.settle_s) / (0.6 * c.settle_s))
            ramp = s * s * (3 - 2 * s)
            r.p_m[:] = self._p_start
            r.dp_m_s[:] = 0.0
            r.sliding_dir_world[:] = 0.0
            r.force_n[:1] = ramp * self.reference.at(0.0)
        else:
            r.p_m[:] = self._p_start
            r.p_m[2] += c.speed_m_s * t_s
            r.dp_m_s[:] = (0.0, 0.0, c.speed_m_s)
            r.sliding_dir_world[:] = (0.0, 0.0, 1.0)
            r.force_n[:1] = self.reference.at(t_s)
        return r

    def result(self) -> dict[str, float | int | str | bool]:
        """Flat metrics (names fixed by the issue) plus the settings used."""
        a = self.trace.arrays()
        c = self.config
        t = a["time_s"]
        window = t >= c.metrics_skip_s
        if not window.any():
            window = t >= 0
        err_contact = a["force_contact_n"][window] - a["force_ref_n"][window]
        err_ft = a["force_ft_n"][window] - a["force_ref_n"][window]
        # Position: distance from the reference in the board plane (y, z); x is force-controlled.
        dp = a["p_world_m"][window][:, 1:] - a["p_ref_m"][window][:, 1:]
        solve = a["solve_time_us"][np.isfinite(a["solve_time_us"])]
        return {
            "force_error_contact_max_n": _max_abs(err_contact),
            "force_error_contact_rms_n": _rms(err_contact),
            "force_error_ft_max_n": _max_abs(err_ft),
            "force_error_ft_rms_n": _rms(err_ft),
            "position_rms_mm": 1e3 * _rms(np.linalg.norm(dp, axis=1)),
            "orientation_error_max_deg": float(np.max(a["orientation_error_deg"][window])) if window.any() else 0.0,
            "qp_failures": self.qp_failures,
            "solve_time_median_us": float(np.median(solve)) if solve.size else math.nan,
            "solve_time_p99_us": float(np.percentile(solve, 99)) if solve.size else math.nan,
            "completed": self.stop_reason is None,
            "stop_reason": self.stop_reason or "",
            "reference": c.reference,
            "reference_description": _describe(self.reference),
            "friction_mu": c.friction_mu,
            "duration_s": c.duration_s,
            "speed_m_s": c.speed_m_s,
            "dt_s": c.dt_s,
            "metrics_skip_s": c.metrics_skip_s,
            "contact_model": c.contact_model,
            "contact_stiffness_n_m": c.contact_stiffness_n_m,
            "contact_damping_n_s_m": c.contact_damping_n_s_m,
            "solver": c.controller.solver,
            "start_x_m": c.start_m[0],
            "start_y_m": c.start_m[1],
            "start_z_m": c.start_m[2],
            "base_z_m": c.base_xyz_m[2],
            "force_kp": c.controller.force_kp,
            "force_ki_per_s": c.controller.force_ki_per_s,
        }


def _angle_deg(R: FloatArray, R_d: FloatArray) -> float:
    """The rotation angle of R_dᵀR; atan2 of sine and cosine stays accurate near 0, where acos does not."""
    E = R_d.T @ R
    sin = 0.5 * math.sqrt((E[2, 1] - E[1, 2]) ** 2 + (E[0, 2] - E[2, 0]) ** 2 + (E[1, 0] - E[0, 1]) ** 2)
    return math.degrees(math.atan2(sin, (np.trace(E) - 1.0) / 2.0))


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else 0.0


def _max_abs(x: FloatArray) -> float:
    return float(np.max(np.abs(x))) if x.size else 0.0


def _describe(reference: ForceReference) -> str:
    return repr(reference)
