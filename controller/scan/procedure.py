"""The scan procedure as a state machine: home → approach → contact → sweep → lift-off → retract → done.

Every transition is logged with its time and reason. A stop request (from a person, the backend, or the safety
layer) is a controlled stop: if the probe touches the patient the force is ramped down and the probe lifted
along its axis, then the arm retracts; the scan ends ``aborted`` with the reason and never restarts by itself.

Per tick the procedure turns the observation into the references of the outer loop and says which contact model
the QP must use: ``free`` while the probe is in the air, ``normal`` while it presses on the skin.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from controller.guidance import LateralGuidance, SurfaceModel, SweepProfile
from controller.guidance.normal import NormalCorrection
from controller.robots.base import Observation
from controller.scan.trajectory import MinJerkPose
from controller.tasks import References
from controller.types import FloatArray


class ScanPhase(enum.Enum):
    HOME = "home"
    APPROACH = "approach"
    CONTACT = "contact"
    SWEEP = "sweep"
    LIFT_OFF = "lift_off"
    RETRACT = "retract"
    DONE = "done"
    ABORTED = "aborted"

    @property
    def finished(self) -> bool:
        return self in (ScanPhase.DONE, ScanPhase.ABORTED)


@dataclass(frozen=True)
class Transition:
    time_s: float
    source: str
    target: str
    reason: str


@dataclass(frozen=True)
class ProcedureConfig:
    home_hold_s: float = 0.2  # still where the arm was first: the F/T bias is checked in free air
    clearance_m: float = 0.06  # hover height above the skin, outside the safety layer's near-patient zone
    approach_speed_m_s: float = 0.05  # far from the patient
    approach_omega_rad_s: float = 0.5
    descent_speed_m_s: float = 0.008  # well under the near-patient cap of 10 mm/s (the PD overshoots a little) ...
    touch_speed_m_s: float = 0.003  # ... and slower over the last ``touch_zone_m`` above the modelled skin
    touch_zone_m: float = 0.012
    contact_threshold_n: float = 1.0  # pressing force that counts as touching
    max_descent_m: float = 0.08  # no contact after this much descent: abort
    force_ramp_s: float = 2.0  # from touch to the target force
    settle_tolerance_n: float = 1.0
    lift_force_n: float = 0.5  # the ramp down ends here, then the contact model goes free
    lift_ramp_s: float = 1.0
    stop_ramp_s: float = 0.3  # on a stop request
    lift_height_m: float = 0.04
    lift_speed_m_s: float = 0.008  # 20 % under the near-patient speed cap (10 mm/s), as the sweep keeps: at the cap
    # itself the lift-off drew a probe-speed warning in every scan
    retract_speed_m_s: float = 0.05
    max_sweep_lag_mm: float = 8.0  # the probe behind its sweep reference by more than this: stop


@dataclass
class ProcedureStatus:
    """What the job reads back after each tick (besides the references)."""

    phase: ScanPhase = ScanPhase.HOME
    contact_mode: str = "free"  # "free" | "normal"
    progress: float = 0.0  # 0..1 along the sweep
    sweep_y_mm: float = math.nan
    lateral_reference_mm: float = math.nan
    imaging: bool = False  # frames are wanted now (in contact and pressing)
    stop_reason: str | None = None
    transitions: list[Transition] = field(default_factory=list)


class ScanProcedure:
    def __init__(
        self,
        surface: SurfaceModel,
        sweep: SweepProfile,
        guidance: LateralGuidance,
        target_force_n: float,
        T_home: FloatArray,
        q_home: FloatArray,
        config: ProcedureConfig | None = None,
        normal_correction: NormalCorrection | None = None,
    ) -> None:
        self.surface, self.sweep, self.guidance = surface, sweep, guidance
        self.normal_correction = normal_correction  # None: the fitted back's normal as it is
        self.target_force_n = target_force_n
        self.config = config or ProcedureConfig()
        self.T_home = np.asarray(T_home, float)
        self.status = ProcedureStatus()
        self.ref = References(q_rad=np.asarray(q_home, float).copy(), force_n=np.zeros(1))
        self._phase_t0 = 0.0
        self._first_s: float | None = None  # the robot clock at the first tick
        self._sweep_clock_s = 0.0
        self._held = False
        self._stop_pending = False  # a stop request not yet turned into lift-off / retract
        self.cleared_to_start = True  # the job holds the arm at home until everything it needs is up
        self.abort_reason: str | None = None
        self._trajectory: MinJerkPose | None = None
        self._force_from_n = 0.0
        self._force_ramp_s = self.config.force_ramp_s
        self._contact_point: FloatArray | None = None
        self._held_pose: tuple[FloatArray, FloatArray] | None = None
        x0, y0 = guidance.x_mm, sweep.start_y_mm
        self._start_frame = surface.frame_at(x0 / 1e3, y0 / 1e3)

    # --- commands --------------------------------------------------------------------------------------------

    def request_stop(self, reason: str) -> None:
        """Controlled stop; the first reason is kept and the scan ends ABORTED with it."""
        if self.abort_reason is None and not self.status.phase.finished:
            self.abort_reason = reason
            self.status.stop_reason = reason
            self._stop_pending = True

    def abort_now(self, reason: str, time_s: float) -> None:
        """The robot can no longer be commanded (its controller faulted or its connection dropped): end ABORTED at
        once, without the lift-off and retract a controlled stop would send; the arm's own protections hold it."""
        if self.status.phase.finished:
            return
        if self.abort_reason is None:
            self.abort_reason = reason
            self.status.stop_reason = reason
        self._stop_pending = False
        self._goto(ScanPhase.ABORTED, time_s, reason)

    def hold(self, held: bool) -> None:
        """Safety HOLD: stop advancing along the spine (keep pose and force) while it lasts."""
        self._held = held

    # --- per tick --------------------------------------------------------------------------------------------

    def step(self, obs: Observation, dt_s: float) -> References:
        phase = self.status.phase
        if self._stop_pending:
            self._stop_pending = False
            self._handle_stop(obs)
            phase = self.status.phase
        if phase is ScanPhase.HOME:
            self._hold_pose(obs)
            if self._first_s is None:
                self._first_s = obs.time_s
            if obs.time_s - self._first_s >= self.config.home_hold_s and self.cleared_to_start:
                self._begin_approach(obs)
        elif phase is ScanPhase.APPROACH:
            self._approach(obs)
        elif phase is ScanPhase.CONTACT:
            self._contact(obs, dt_s)
        elif phase is ScanPhase.SWEEP:
            self._sweep(obs, dt_s)
        elif phase is ScanPhase.LIFT_OFF:
            self._lift_off(obs)
        elif phase is ScanPhase.RETRACT:
            self._retract(obs)
        else:
            self._hold_pose(obs)
        self.status.imaging = self.status.phase in (ScanPhase.CONTACT, ScanPhase.SWEEP) and (
            self.status.contact_mode == "normal"
        )
        return self.ref

    # --- phases ------------------------------------------------------------------------------------------------

    def _goto(self, phase: ScanPhase, t: float, reason: str) -> None:
        self.status.transitions.append(Transition(t, self.status.phase.value, phase.value, reason))
        self.status.phase = phase
        self._phase_t0 = t
        self._held_pose = None

    def _set_pose_reference(self, sample_p: FloatArray, sample_R: FloatArray) -> None:
        r = self.ref
        r.p_m[:] = sample_p
        r.R = sample_R
        r.dp_m_s.fill(0.0)
        r.ddp_m_s2.fill(0.0)
        r.omega_rad_s.fill(0.0)
        r.domega_rad_s2.fill(0.0)

    def _follow(self, t: float) -> bool:
        assert self._trajectory is not None
        s = self._trajectory.at(t - self._phase_t0)
        r = self.ref
        r.p_m[:], r.dp_m_s[:], r.ddp_m_s2[:] = s.p_m, s.dp_m_s, s.ddp_m_s2
        r.R, r.omega_rad_s[:], r.domega_rad_s2[:] = s.R, s.omega_rad_s, s.domega_rad_s2
        r.sliding_dir_world[:] = 0.0
        return self._trajectory.done(t - self._phase_t0)

    def _begin_approach(self, obs: Observation) -> None:
        c, start = self.config, self._start_frame
        hover = start.p_world_m + c.clearance_m * start.normal_world
        self._trajectory = MinJerkPose.with_speed(
            obs.p_world_probe_m,
            obs.R_world_probe,
            hover,
            start.R_world_probe,
            c.approach_speed_m_s,
            c.approach_omega_rad_s,
        )
        self._goto(ScanPhase.APPROACH, obs.time_s, "scan started")
        self._follow(obs.time_s)

    def _approach(self, obs: Observation) -> None:
        if self._follow(obs.time_s):
            start = self._start_frame
            self._descent = 0.0
            self._descent_from = start.p_world_m + self.config.clearance_m * start.normal_world
            self._goto(ScanPhase.CONTACT, obs.time_s, "above the start point")

    def _contact(self, obs: Observation, dt_s: float) -> None:
        c, start, r = self.config, self._start_frame, self.ref
        if self.status.contact_mode == "free":
            above_skin = c.clearance_m - self._descent
            speed = c.descent_speed_m_s if above_skin > c.touch_zone_m else c.touch_speed_m_s
            self._descent = descent = min(self._descent + speed * dt_s, c.max_descent_m)
            self._set_pose_reference(self._descent_from - descent * start.normal_world, start.R_world_probe)
            r.dp_m_s[:] = -speed * start.normal_world
            if obs.pressing_force_n >= c.contact_threshold_n:
                self.status.contact_mode = "normal"
                self._force_from_n = obs.pressing_force_n
                self._contact_t0 = obs.time_s
                self._contact_point = obs.p_world_probe_m.copy()
                self.status.transitions.append(
                    Transition(obs.time_s, "contact", "contact", f"touched at {obs.pressing_force_n:.2f} N")
                )
            elif descent >= c.max_descent_m:
                self.request_stop(f"no contact after {1e3 * c.max_descent_m:.0f} mm of descent")
            return
        assert self._contact_point is not None
        R = self._oriented(start.R_world_probe, obs, dt_s)
        self._set_pose_reference(self._contact_point, R)
        np.negative(R[:, 2], out=r.contact_normal_world)
        ramp = _smoothstep((obs.time_s - self._contact_t0) / c.force_ramp_s)
        r.force_n[0] = self._force_from_n + ramp * (self.target_force_n - self._force_from_n)
        if ramp >= 1.0 and abs(obs.pressing_force_n - self.target_force_n) < c.settle_tolerance_n:
            self._goto(ScanPhase.SWEEP, obs.time_s, f"pressing {obs.pressing_force_n:.2f} N")
            self._sweep_clock_s = 0.0

    def _sweep(self, obs: Observation, dt_s: float) -> None:
        if not self._held:
            self._sweep_clock_s += dt_s
        y_mm, dy_mm_s, progress = self.sweep.sample(self._sweep_clock_s)
        if self._held:
            dy_mm_s = 0.0
        x_mm = self.guidance.reference_mm(y_mm, dt_s)
        frame = self.surface.frame_at(x_mm / 1e3, y_mm / 1e3)
        r = self.ref
        # In place, without temporaries: this runs every tick of the sweep.
        cranial = frame.cranial_world
        if dy_mm_s > 0:
            r.sliding_dir_world[:] = cranial
        else:
            r.sliding_dir_world.fill(0.0)
        R = self._oriented(frame.R_world_probe, obs, dt_s)
        self._set_pose_reference(frame.p_world_m, R)
        np.multiply(cranial, 1e-3 * dy_mm_s, out=r.dp_m_s)
        np.negative(R[:, 2], out=r.contact_normal_world)  # the outward skin normal, as corrected by the contact
        r.force_n[0] = self.target_force_n
        self.status.progress = progress
        self.status.sweep_y_mm, self.status.lateral_reference_mm = y_mm, x_mm
        lag_mm = 1e3 * float((frame.p_world_m - obs.p_world_probe_m) @ cranial)
        if lag_mm > self.config.max_sweep_lag_mm:
            # Something holds the probe back (a step in the skin, a hand on the probe): do not drag it on.
            self.request_stop(f"the probe lags the sweep by {lag_mm:.1f} mm (limit {self.config.max_sweep_lag_mm} mm)")
        if self._sweep_clock_s >= self.sweep.duration_s:
            self._begin_lift_off(obs, "reached the end of the sweep", self.config.lift_ramp_s)

    def _oriented(self, R_surface: FloatArray, obs: Observation, dt_s: float) -> FloatArray:
        """The orientation reference from the fitted back, corrected by the contact's own normal while pressing."""
        correction = self.normal_correction
        if correction is None:
            return R_surface
        correction.update(obs.R_world_probe, obs.p_world_probe_m, obs.wrench_world, dt_s)
        return correction.apply(R_surface)

    def _begin_lift_off(self, obs: Observation, reason: str, ramp_s: float) -> None:
        self._goto(ScanPhase.LIFT_OFF, obs.time_s, reason)
        self._force_from_n = float(self.ref.force_n[0])
        self._force_ramp_s = ramp_s
        self._lift_point = obs.p_world_probe_m.copy()
        self._lift_R = obs.R_world_probe.copy()
        self._trajectory = None
        self.ref.sliding_dir_world[:] = 0.0

    def _lift_off(self, obs: Observation) -> None:
        c, r = self.config, self.ref
        t = obs.time_s - self._phase_t0
        if self.status.contact_mode == "normal":
            self._set_pose_reference(self._lift_point, self._lift_R)
            ramp = _smoothstep(t / self._force_ramp_s)
            r.force_n[0] = self._force_from_n + ramp * (c.lift_force_n - self._force_from_n)
            if ramp >= 1.0:
                self._release_contact(obs)
            return
        if self._trajectory is None:  # stopped before touching: nothing to lift
            self._begin_retract(obs, "lift-off not needed")
        elif self._follow(obs.time_s):
            self._begin_retract(obs, "lifted off")

    def _release_contact(self, obs: Observation) -> None:
        """Contact control ends; the probe lifts along its own axis."""
        c = self.config
        self.status.contact_mode = "free"
        above = obs.p_world_probe_m - c.lift_height_m * obs.R_world_probe[:, 2]
        self._trajectory = MinJerkPose.with_speed(
            obs.p_world_probe_m, obs.R_world_probe, above, obs.R_world_probe, c.lift_speed_m_s, 0.2
        )
        self._phase_t0 = obs.time_s

    def _begin_retract(self, obs: Observation, reason: str) -> None:
        self._trajectory = MinJerkPose.with_speed(
            obs.p_world_probe_m,
            obs.R_world_probe,
            self.T_home[:3, 3],
            self.T_home[:3, :3],
            self.config.retract_speed_m_s,
            0.5,
        )
        self._goto(ScanPhase.RETRACT, obs.time_s, reason)

    def _retract(self, obs: Observation) -> None:
        if self._follow(obs.time_s):
            if self.abort_reason is not None:
                self._goto(ScanPhase.ABORTED, obs.time_s, self.abort_reason)
            else:
                self._goto(ScanPhase.DONE, obs.time_s, "retracted")

    def _hold_pose(self, obs: Observation) -> None:
        if self._held_pose is None:
            self._held_pose = (obs.p_world_probe_m.copy(), obs.R_world_probe.copy())
        self._set_pose_reference(*self._held_pose)

    def _handle_stop(self, obs: Observation) -> None:
        phase, reason = self.status.phase, self.abort_reason or "stop"
        in_contact = phase in (ScanPhase.CONTACT, ScanPhase.SWEEP) and self.status.contact_mode == "normal"
        if in_contact and obs.pressing_force_n < self.config.contact_threshold_n:
            # Already off the skin (pushed away): ramping the force down from its reference would press the probe
            # back on first. Lift straight away instead.
            self._begin_lift_off(obs, f"stop: {reason}", self.config.stop_ramp_s)
            self._release_contact(obs)
        elif in_contact:
            self._begin_lift_off(obs, f"stop: {reason}", self.config.stop_ramp_s)
        elif phase is ScanPhase.HOME:
            self._goto(ScanPhase.ABORTED, obs.time_s, f"stop before moving: {reason}")
        elif phase in (ScanPhase.APPROACH, ScanPhase.CONTACT):
            self.status.contact_mode = "free"
            self._begin_retract(obs, f"stop: {reason}")
        elif phase is ScanPhase.LIFT_OFF:
            self._force_ramp_s = min(self._force_ramp_s, self.config.stop_ramp_s)
        # RETRACT continues; it ends ABORTED because abort_reason is set.


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)
