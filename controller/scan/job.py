"""``ScanJob``: the autonomous scoliosis scan as a worker job (start / step / request_stop / result).

One tick has one shape (the worker's loop): read → safety → references → outer loop → QP → filter → send →
imaging bookkeeping → telemetry. Each section is timed. Ultrasound frames are rendered and detected off the tick
(``controller.scan.imaging``); the tick only submits a request every frame period and applies the detection one
period later.
"""

from __future__ import annotations

import math
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.control import ControllerConfig, ForceMotionController, QpFailurePolicy
from controller.dynamics import ArmModel
from controller.errors import ConfigError, QpError
from controller.guidance import LateralGuidance, SurfaceModel, SweepProfile
from controller.qp import ContactModel
from controller.robots.base import Action, FloatArray, Observation
from controller.robots.config import ContactSettings, SimConfig, SoftSkinSpec
from controller.safety import (
    Box,
    CommandFilter,
    FilterLimits,
    MotionLimits,
    Phase,
    SafetyConfig,
    SafetyMonitor,
    Verdict,
)
from controller.scan.imaging import (
    STORED_PIXEL_MM,
    FrameRequest,
    FrameResult,
    ImagingError,
    ImagingPipeline,
    make_imaging,
)
from controller.scan.plan import ScanPlan, ScanPlanError
from controller.scan.procedure import ProcedureConfig, ScanPhase, ScanProcedure
from controller.worker.job import Frame, JobSafetyEvent, JobTick

# Default impedance when no approved gains file is given: isotropic, critically damped for the apparent mass and
# inertia the learned gains are scaled by (controller.impedance.gains), inside the xArm's admittance range.
DEFAULT_STIFFNESS_N_M = 800.0
DEFAULT_ROT_STIFFNESS_NM_RAD = 8.0
Q_SEED_DOWN_RAD = np.array([0.48, 0.2, -0.94, 0.0, 0.74, -2.66])  # elbow up, probe down, in front of the base
HOME_HEIGHT_M = 0.20  # home pose above the sweep's start point
ZERO_CHECK_TICKS = 100  # free-air samples for the F/T bias check before the approach
SAFETY_REPORT_PERIOD_S = 1.0  # a lasting warning is reported at most this often
DETECTOR_FRAME_WIDTH_PX = 640.0  # the frame the detection's x_px, y_px refer to (controller.scan.imaging)
TICK_SECTIONS = ("read", "safety", "references", "control", "send", "imaging")  # timed in this order
PHASE_FOR_SAFETY = {
    ScanPhase.HOME: Phase.IDLE,
    ScanPhase.APPROACH: Phase.APPROACH,
    ScanPhase.CONTACT: Phase.CONTACT,
    ScanPhase.SWEEP: Phase.SWEEP,
    ScanPhase.LIFT_OFF: Phase.CONTACT,
    ScanPhase.RETRACT: Phase.RETRACT,
    ScanPhase.DONE: Phase.IDLE,
    ScanPhase.ABORTED: Phase.IDLE,
}


@dataclass
class SweepRecord:
    """Samples of the sweep phase for the report (force against target, detections)."""

    force_error_n: list[float] = field(default_factory=list)
    detected_offset_mm: list[float] = field(default_factory=list)
    truth_offset_mm: list[float] = field(default_factory=list)
    frames: int = 0
    detected: int = 0
    qp_failures: int = 0
    started_s: float = math.nan
    ended_s: float = math.nan


class ScanJob:
    dt_s: float = 1e-3

    def __init__(self, plan: ScanPlan, controller_config: ControllerConfig | None = None) -> None:
        from models.errors import ModelsError
        from models.phantom import load_phantom

        self.plan = plan
        try:
            self.phantom = load_phantom(Path(plan.phantom_dir))
        except (ModelsError, OSError, ValueError) as error:
            raise ScanPlanError(f"phantom_dir={plan.phantom_dir}: {error}") from error
        self.schedule = self._load_schedule(plan.gains_file)
        self.controller_config = controller_config or ControllerConfig()
        self.T_world_patient = np.eye(4)
        self.T_world_patient[:3, 3] = plan.patient_origin_world_m
        tips_y = [level.sp_tip_mm[1] for level in self.phantom.truth.levels]
        skin_y0, skin_y1 = self.phantom.y_range_mm
        start = plan.start_y_mm if plan.start_y_mm is not None else min(tips_y) - 15.0
        end = plan.end_y_mm if plan.end_y_mm is not None else max(tips_y) + 15.0
        margin = 45.0  # the 80 mm face must stay on the skin mesh
        if start < skin_y0 - margin or end > skin_y1 + margin:
            raise ScanPlanError(
                f"sweep {start:.0f}–{end:.0f} mm leaves the phantom's skin "
                f"({skin_y0 - margin:.0f}–{skin_y1 + margin:.0f} mm)"
            )
        self.sweep = SweepProfile(start, end, plan.speed_mm_s)
        self.surface = SurfaceModel(
            self.phantom, self.T_world_patient, y_range_m=((start - 60) / 1e3, (end + 60) / 1e3)
        )
        self.safety_config = self._safety_config()
        self.safety_config.validate_for_scan()  # refuses to run with any protection disabled
        self._stamps = array("d")  # per tick, the len(TICK_SECTIONS) + 1 perf_counter readings around the sections
        self.record = SweepRecord()
        self.safety_events: list[dict[str, Any]] = []
        self._event_last: dict[tuple[str, str], float] = {}
        self._event_repeats: dict[tuple[str, str], int] = {}
        self._reported_events: list[Any] = []
        self.verdict = Verdict.CONTINUE  # this tick's safety verdict, whether or not its events were reported
        self._started = False
        self._done = False
        self._link_alive = True

    # --- set-up ---------------------------------------------------------------------------------------------

    @staticmethod
    def _load_schedule(gains_file: Path | None) -> Any:
        if gains_file is None:
            return None
        from controller.impedance.errors import ImpedanceError
        from controller.impedance.gains_file import load_schedule

        try:
            return load_schedule(Path(gains_file))
        except (ImpedanceError, OSError, ValueError) as error:
            raise ScanPlanError(f"gains_file={gains_file}: {error}") from error

    def _patient_box(self, top_above_skin_m: float) -> Box:
        ys = np.linspace(self.sweep.start_y_mm, self.sweep.end_y_mm, 40) / 1e3
        xs = np.linspace(-0.06, 0.06, 7)
        heights = self.phantom.skin_height_m(xs[:, None], ys[None, :])
        o = self.T_world_patient[:3, 3]
        return Box(
            lo_m=(o[0] - 0.15, o[1] + ys[0] - 0.06, o[2] - 0.03),
            hi_m=(o[0] + 0.15, o[1] + ys[-1] + 0.06, o[2] + float(np.max(heights)) + top_above_skin_m),
        )

    def _safety_config(self) -> SafetyConfig:
        workspace = self._patient_box(0.45)
        near = self._patient_box(0.02)
        return SafetyConfig(motion=MotionLimits(workspace=workspace, near_patient=near))

    def start(self) -> None:
        plan = self.plan
        from controller.robots.sim import SimRobot

        contact = self.phantom.contact_stiffness_n_m, self.phantom.contact_damping_n_s_m
        skin = SoftSkinSpec(
            name="skin",
            heightfield_path=str(Path(plan.phantom_dir) / "skin_heightfield.npz"),
            T_world_body=tuple(tuple(float(v) for v in row) for row in self.T_world_patient),
            contact=ContactSettings(contact[0], contact[1], plan.friction_mu),
            visual_obj_path=str(Path(plan.phantom_dir) / "skin.obj"),
        )
        self.robot = SimRobot(SimConfig(bodies=(skin,)))
        self.model = ArmModel()
        self.controller = ForceMotionController(self.model, ContactModel.free(), self.controller_config)
        self.failure_policy = QpFailurePolicy(max_hold_ticks=self.safety_config.watchdog.qp_fail_stop_ticks)
        x0_mm = 0.0  # the probe starts on the midline; the detector takes over from there
        start_frame = self.surface.frame_at(x0_mm / 1e3, self.sweep.start_y_mm / 1e3)
        T_home = np.eye(4)
        T_home[:3, :3] = start_frame.R_world_probe
        T_home[:3, 3] = start_frame.p_world_m + HOME_HEIGHT_M * start_frame.normal_world
        ik = self.model.inverse_kinematics(T_home, Q_SEED_DOWN_RAD)
        if not ik.converged:
            raise ConfigError(
                f"the home pose above the start is not reachable (IK residual {ik.position_error_m:.4f} m)"
            )
        self.q_home = ik.q_rad
        self.guidance = LateralGuidance(x0_mm, self.sweep.start_y_mm)
        self.procedure = ScanProcedure(
            self.surface, self.sweep, self.guidance, plan.target_force_n, T_home, self.q_home, ProcedureConfig()
        )
        self.imaging: ImagingPipeline = make_imaging(plan.imaging, Path(plan.phantom_dir), plan.render_scale)
        self.imaging.start()
        self.robot.connect()
        self.robot.reset_joint_state(self.q_home)
        self.monitor = SafetyMonitor(self.safety_config)
        self.monitor.start(0.0)
        near = self.safety_config.motion
        limits = FilterLimits.from_safety(
            self.safety_config, near_patient=False, ddq_max_rad_s2=(20.0,) * 6, dq_max_rad_s=(1.5,) * 6
        )
        self.command_filter = CommandFilter(limits, self.dt_s)
        self._near_cap = near.speed_near_patient_m_s
        self._far_cap = near.speed_far_m_s
        self._frame_period_s = 1.0 / plan.frame_rate_hz
        self._next_capture_s = 0.0
        self._seq = 0
        self._pending: list[tuple[int, float, FloatArray, FloatArray]] = []  # seq, due time, T_world_probe, wrench
        self.imaging_error: str | None = None  # why the imaging pipeline stopped answering, once it has
        self._zero_samples: list[FloatArray] = []
        self._phase_seen = ScanPhase.HOME
        self._gain_buffer = self.schedule.buffer() if self.schedule is not None else None
        self._set_default_gains()
        self._last_detection: FrameResult | None = None
        self._force_last = np.zeros(0)
        self._warm_up()
        self._started = True

    def _warm_up(self) -> None:
        """Compile every numba kernel of the tick now, for both contact models, while the worker is in its set-up
        phase: a first compilation later (entering contact) holds the GIL for a second or two, which starves the
        threads that carry the worker's heartbeats. The robot is not commanded; controller state is reset after."""
        obs = self.robot.get_observation()
        ref = self.procedure.ref
        for contact in (ContactModel.normal(self.plan.friction_mu), ContactModel.free()):
            self.controller.set_contact(contact)
            self._set_default_gains()
            ref.force_n[:] = 1.0
            out = self.controller.step(obs, ref, self.dt_s)
            self.command_filter.apply(
                obs.q_rad, obs.dq_rad_s, out.action.ddq_rad_s2, self.model.state.J_world[:3], obs.p_world_probe_m
            )
        ref.force_n[:] = 0.0
        self.surface.frame_at(0.0, self.sweep.start_y_mm / 1e3)
        self.robot.warm_up_contacts()

    def _set_default_gains(self) -> None:
        from controller.impedance.gains import APPARENT_INERTIA_KG_M2, APPARENT_MASS_KG

        k, kr = DEFAULT_STIFFNESS_N_M, DEFAULT_ROT_STIFFNESS_NM_RAD
        d = 2.0 * math.sqrt(k * APPARENT_MASS_KG)  # damping ratio 1
        dr = 2.0 * math.sqrt(kr * APPARENT_INERTIA_KG_M2)
        eye = np.eye(3)
        self.controller.position.set_impedance(k * eye, d * eye, APPARENT_MASS_KG)
        self.controller.orientation.set_impedance(kr * eye, dr * eye, APPARENT_INERTIA_KG_M2)

    # --- worker interface -----------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        return self._done

    def request_stop(self, reason: str) -> None:
        self.procedure.request_stop(reason)

    def set_link_alive(self, alive: bool) -> None:
        """The worker shell's view of the backend link (its watchdog); the safety monitor's heartbeat follows it."""
        self._link_alive = alive

    def step(self) -> JobTick:
        pc = time.perf_counter
        t0 = pc()
        obs = self.robot.get_observation()
        t1 = pc()
        self._safety(obs)
        if self.procedure.status.phase is ScanPhase.HOME:
            self._check_imaging_ready()
        t2 = pc()
        ref = self.procedure.step(obs, self.dt_s)
        self._apply_contact_mode()
        self._apply_gains()
        t3 = pc()
        action = self._control(obs, ref)
        t4 = pc()
        self.robot.send_action(action)
        t5 = pc()
        frame = self._imaging(obs)
        t6 = pc()
        self._stamps.extend((t0, t1, t2, t3, t4, t5, t6))
        pressing_n = obs.pressing_force_n
        status = self.procedure.status
        if status.phase is ScanPhase.SWEEP:
            if math.isnan(self.record.started_s):
                self.record.started_s = obs.time_s
            self.record.ended_s = obs.time_s
            self.record.force_error_n.append(pressing_n - float(ref.force_n[0]))
        if status.phase.finished and not self._done:
            self._done = True
            self.close()
        return self._tick(obs, pressing_n, ref, frame, self._reported_events)

    @property
    def sections(self) -> dict[str, FloatArray]:
        """Each tick section's durations [µs], one per tick so far (the readings are stored, the differences made
        here: a tick spends a few µs less on its own timing)."""
        if not self._stamps:
            return {}
        stamps = np.frombuffer(self._stamps, dtype=float).reshape(-1, len(TICK_SECTIONS) + 1)
        durations_us = np.diff(stamps, axis=1) * 1e6
        return {name: durations_us[:, i] for i, name in enumerate(TICK_SECTIONS)}

    def close(self) -> None:
        if self._started:
            self.imaging.close()
            self.robot.disconnect()
            self._started = False

    # --- sections ------------------------------------------------------------------------------------------

    def _safety(self, obs: Observation) -> Any:
        status = self.procedure.status
        if self._phase_seen is not status.phase:
            self._phase_seen = status.phase
            self.monitor.set_phase(PHASE_FOR_SAFETY[status.phase], obs.time_s)
        if self._link_alive:
            self.monitor.heartbeat(obs.time_s)
        if len(self._zero_samples) < ZERO_CHECK_TICKS:
            self._zero_samples.append(obs.wrench_world.copy())
            if len(self._zero_samples) == ZERO_CHECK_TICKS:
                self.monitor.zero_check(np.mean(self._zero_samples, axis=0), obs.time_s)
        decision = self.monitor.check(obs)
        self.verdict = decision.verdict
        self._reported_events = [e for e in self.monitor.pop_events() if self._report_event(e)]
        if decision.verdict is Verdict.STOP:
            request = self.monitor.stop_request
            reason = f"safety: {request.reason.value} ({request.detail})" if request is not None else "safety stop"
            self.procedure.request_stop(reason)
        self.procedure.hold(decision.verdict is Verdict.HOLD)
        return decision

    def _report_event(self, event: Any) -> bool:
        """Whether a safety event is recorded and published: every stop, and a warning or hold the first time and
        then at most once a second while it lasts (with how often it recurred), so that a speed hovering at its cap
        does not become a thousand database rows a second."""
        key = (event.rule.value, event.verdict.name.lower())
        last = self._event_last.get(key)
        self._event_repeats[key] = self._event_repeats.get(key, 0) + 1
        if event.verdict is not Verdict.STOP and last is not None and event.time_s - last < SAFETY_REPORT_PERIOD_S:
            return False
        self._event_last[key] = event.time_s
        self.safety_events.append(
            {
                "time_s": event.time_s,
                "rule": key[0],
                "verdict": key[1],
                "value": event.value,
                "limit": event.limit,
                "unit": event.unit,
                "occurrences": self._event_repeats.pop(key),
            }
        )
        return True

    def _check_imaging_ready(self) -> None:
        """The arm stays at home until the imaging pipeline has started; if it cannot, the scan ends there."""
        try:
            self.procedure.cleared_to_start = self.imaging_error is None and self.imaging.ready()
        except ImagingError as error:
            self.imaging_error = str(error)
            self.procedure.cleared_to_start = False
            self.procedure.request_stop(f"imaging: {error}")

    def _apply_contact_mode(self) -> None:
        wanted = self.procedure.status.contact_mode
        if wanted != self.controller.contact.name:
            mu = self.plan.friction_mu
            self.controller.set_contact(ContactModel.normal(mu) if wanted == "normal" else ContactModel.free())
            self._set_default_gains()

    def _apply_gains(self) -> None:
        if self._gain_buffer is None or self.procedure.status.phase is not ScanPhase.SWEEP:
            return
        from controller.impedance.gains import APPARENT_INERTIA_KG_M2, APPARENT_MASS_KG

        buf = self._gain_buffer
        self.schedule.write_progress_into(self.procedure.status.progress, buf)
        self.controller.position.set_impedance(buf.K_u_P, buf.K_u_D, APPARENT_MASS_KG)
        self.controller.orientation.set_impedance(buf.K_R_P, buf.K_R_D, APPARENT_INERTIA_KG_M2)

    def _control(self, obs: Observation, ref: Any) -> Action:
        try:
            out = self.controller.step(obs, ref, self.dt_s)
            self.failure_policy.on_success()
            self.monitor.note_qp(True, obs.time_s)
            action = out.action
            self._force_last = out.force_command
        except QpError as error:
            self.record.qp_failures += 1
            self.monitor.note_qp(False, obs.time_s)
            decision = self.failure_policy.on_failure(
                error, self.model, obs.q_rad, obs.dq_rad_s, self.controller.contact, self._force_last
            )
            if decision.stop:
                self.procedure.request_stop(decision.reason)
            return decision.action
        # Keep the commanded tip motion inside the workspace and under the speed cap (near the patient: 10 mm/s).
        near = self.procedure.status.contact_mode == "normal" or self.procedure.status.phase is ScanPhase.CONTACT
        filtered = self.command_filter.apply(
            obs.q_rad,
            obs.dq_rad_s,
            action.ddq_rad_s2,
            self.model.state.J_world[:3],
            obs.p_world_probe_m,
            self._near_cap if near else self._far_cap,
        )
        if filtered.limited:
            # Torque for the filtered acceleration: τ + M (q̈_f − q̈).
            tau = action.tau_nm + self.model.mass_matrix(obs.q_rad) @ (filtered.ddq_rad_s2 - action.ddq_rad_s2)
            action = Action(tau_nm=tau, ddq_rad_s2=filtered.ddq_rad_s2)
        return action

    def _imaging(self, obs: Observation) -> Frame | None:
        """Submit a frame request every period while pressing; apply the detection due now (one period later).

        A pipeline that fails (``ImagingError``: its detector process died or stopped answering) is not asked again
        and is silence to the safety monitor, whose detector watchdog then holds and stops the scan; letting the
        error out of the tick would end the job without lift-off and retract."""
        frame = None
        t = obs.time_s
        if self._pending and t + 1e-9 >= self._pending[0][1]:
            seq, _, T_world_probe, wrench = self._pending.pop(0)
            try:
                result = self.imaging.result(seq)
            except ImagingError as error:
                self.imaging_error, self._pending = str(error), []
            else:
                frame = self._use_result(result, T_world_probe, wrench)
        if self.procedure.status.imaging and self.imaging_error is None and t + 1e-9 >= self._next_capture_s:
            T_patient_probe = self.surface.to_patient(obs.T_world_probe)
            self.imaging.submit(FrameRequest(self._seq, t, T_patient_probe, max(obs.pressing_force_n, 0.0)))
            self._pending.append(
                (self._seq, t + self._frame_period_s, obs.T_world_probe.copy(), obs.wrench_world.copy())
            )
            self._seq += 1
            self._next_capture_s = t + self._frame_period_s
        return frame

    def _use_result(self, result: FrameResult, T_world_probe: FloatArray, wrench: FloatArray) -> Frame:
        self.monitor.detector_output(result.time_s + self._frame_period_s)
        T_patient_probe = self.surface.to_patient(T_world_probe)
        y_mm = 1e3 * T_patient_probe[1, 3]
        measurement = None
        if result.present:
            # The process lies along the probe's x axis from the face centre: its lateral position in frame P.
            measurement = 1e3 * (T_patient_probe[0, 3] + T_patient_probe[0, 0] * result.lateral_offset_mm / 1e3)
        estimate = self.guidance.update(y_mm, measurement, result.confidence)
        self._last_detection = result
        in_sweep = self.procedure.status.phase is ScanPhase.SWEEP
        if in_sweep:
            self.record.frames += 1
            if result.present and result.confidence >= self.guidance.config.min_confidence:
                self.record.detected += 1
                self.record.detected_offset_mm.append(result.lateral_offset_mm)
            if result.truth_lateral_mm is not None:
                self.record.truth_offset_mm.append(result.truth_lateral_mm)
        return Frame(
            time_s=result.time_s,
            image=result.image,
            T_world_probe=T_world_probe,
            wrench_world=wrench,
            detection={
                "present": float(result.present),
                "confidence": result.confidence,
                "lateral_offset_mm": result.lateral_offset_mm,
                "x_px": result.x_px,  # in the detector's frame, DETECTOR_FRAME_WIDTH_PX wide (not the stored image)
                "y_px": result.y_px,
                "frame_width_px": DETECTOR_FRAME_WIDTH_PX,
                "accepted": float(estimate.accepted),
                "track_x_mm": estimate.x_mm,
                "pixel_mm": STORED_PIXEL_MM,
                "in_sweep": float(in_sweep),
            },
        )

    def _tick(self, obs: Observation, pressing_n: float, ref: Any, frame: Frame | None, events: Any) -> JobTick:
        status = self.procedure.status
        last = self._last_detection
        values = {
            "progress": status.progress,
            "sweep_y_mm": status.sweep_y_mm,
            "lateral_reference_mm": status.lateral_reference_mm,
            "lateral_offset_mm": last.lateral_offset_mm if last and last.present else math.nan,
            "detection_confidence": last.confidence if last else math.nan,
        }
        return JobTick(
            time_s=obs.time_s,
            state=status.phase.value,
            done=self._done,
            force_n=pressing_n,
            target_force_n=float(ref.force_n[0]) if status.contact_mode == "normal" else 0.0,
            T_world_probe=obs.T_world_probe,
            values=values,
            frame=frame,
            safety_events=tuple(
                JobSafetyEvent(
                    e.rule.value,
                    # Four significant digits: a speed just over its cap must not read as equal to it
                    # ("0.01514 m/s (limit 0.015)", not "0.0151 (limit 0.015)" or "0.01 (limit 0.01)").
                    f"{e.rule.value}: {e.value:.4g} {e.unit} (limit {e.limit:.4g})",
                    {"verdict": e.verdict.name.lower(), "value": e.value, "limit": e.limit, "unit": e.unit},
                )
                for e in events
                if e.verdict >= Verdict.WARN
            )
            if events
            else (),
        )

    # --- result ---------------------------------------------------------------------------------------------

    def result(self) -> dict[str, Any]:
        r = self.record
        force = np.asarray(r.force_error_n)
        detected = np.asarray(r.detected_offset_mm)
        truth = np.asarray(r.truth_offset_mm)
        status = self.procedure.status
        return {
            "state": status.phase.value,
            "stop_reason": self.procedure.abort_reason,
            "force": {
                "target_n": self.plan.target_force_n,
                "rms_error_n": float(np.sqrt(np.mean(force**2))) if force.size else math.nan,
                "max_abs_error_n": float(np.max(np.abs(force))) if force.size else math.nan,
            },
            "tracking": {
                "lateral_rms_mm": float(np.sqrt(np.mean(detected**2))) if detected.size else math.nan,
                "lateral_rms_truth_mm": float(np.sqrt(np.mean(truth**2))) if truth.size else math.nan,
                "detection_rate": r.detected / r.frames if r.frames else 0.0,
            },
            "frames": r.frames,
            "durations": {
                "sweep_s": r.ended_s - r.started_s if r.frames else 0.0,
                "total_s": self.robot.time_s if hasattr(self, "robot") else 0.0,
            },
            "transitions": [t.__dict__ for t in status.transitions],
            "safety_events": self.safety_events,
            "qp_failures": r.qp_failures,
            "sweep": {
                "start_y_mm": self.sweep.start_y_mm,
                "end_y_mm": self.sweep.end_y_mm,
                "speed_mm_s": self.sweep.speed_mm_s,
            },
            "tick_sections_median_us": {k: float(np.median(v)) for k, v in self.sections.items()},
        }
