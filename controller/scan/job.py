"""``ScanJob``: the autonomous scoliosis scan as a worker job (start / step / request_stop / result).

A job is given its parts (``ScanParts``: robot, ultrasound source, surface source, region, calibration) and the
geometry planned from what they measured (``ScanJob.prepared`` measures and plans, with nothing moving); it never
builds the world it runs in, so the same job drives the simulation and a real arm.

One tick has one shape (the worker's loop): read → safety → references → outer loop → QP → filter → send →
imaging bookkeeping → telemetry. Each section is timed. Images are detected off the tick
(``controller.scan.detection``); the tick hands over what its source delivered and applies each detection when
it is due, at the pose the probe had when the image was taken (its timestamp minus the probe's image lag).
"""

from __future__ import annotations

import contextlib
import math
import time
from array import array
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from controller.control import ControllerConfig, ForceMotionController, QpFailurePolicy
from controller.dynamics import ArmModel
from controller.errors import QpError, RobotError, SensingError
from controller.guidance import LateralGuidance
from controller.guidance.normal import NormalCorrection
from controller.job import Frame, JobSafetyEvent, JobTick
from controller.qp import ContactModel
from controller.robots.base import Action, Observation
from controller.safety import CommandFilter, FilterLimits, Phase, Rule, SafetyMonitor, Verdict
from controller.scan.detection import (
    STORED_PIXEL_MM,
    DetectionError,
    DetectionResult,
    T_probe_stored_image_mm,
    make_detection,
)
from controller.scan.geometry import ScanGeometry, arm_polyline, plan_geometry
from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan, ScanPlanError
from controller.scan.procedure import ProcedureConfig, ScanPhase, ScanProcedure
from controller.scan.report import (
    Durations,
    ForceSummary,
    RegionRecord,
    SafetyEventRecord,
    ScanReport,
    SensingSummary,
    SweepSummary,
    TrackingSummary,
    TransitionRecord,
)
from controller.sensing.poses import PoseHistory
from controller.sensing.surface import SurfaceMeasurement
from controller.sensing.ultrasound import UltrasoundImage
from controller.types import FloatArray

# Default impedance when no approved gains file is given: isotropic, critically damped for the apparent mass and
# inertia the learned gains are scaled by (controller.impedance.gains), inside the xArm's admittance range.
DEFAULT_STIFFNESS_N_M = 800.0
DEFAULT_ROT_STIFFNESS_NM_RAD = 8.0
ZERO_CHECK_TICKS = 100  # free-air samples for the F/T bias check before the approach
SAFETY_REPORT_PERIOD_S = 1.0  # a lasting warning is reported at most this often
DETECTION_LATENCY_S = 0.02  # on the simulated clock: an image's detection is applied this long after it arrived
POSE_HISTORY_S = 2.0  # longer than any image lag a calibration accepts
DETECTOR_FRAME_WIDTH_PX = 640.0  # the frame the detection's x_px, y_px refer to (controller.scan.imaging)
T_PROBE_STORED_IMAGE_MM = T_probe_stored_image_mm()  # a published frame's pixels -> probe [mm]
# Stops that say the F/T reading itself is wrong (the controller then stops planning the motion under it).
SENSOR_RULES = frozenset(
    {Rule.SENSOR_NONFINITE, Rule.SENSOR_STALE, Rule.SENSOR_SATURATED, Rule.SENSOR_BIAS, Rule.ZERO_CHECK_MISSING}
)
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
    reached_y_mm: float = math.nan  # how far along S's y the sweep's reference got (a stopped sweep's reach)


@dataclass(frozen=True)
class PendingDetection:
    seq: int
    due_s: float  # simulated clock: when the detection is applied


class ScanJob:
    def __init__(
        self,
        plan: ScanPlan,
        parts: ScanParts,
        geometry: ScanGeometry,
        measurement: SurfaceMeasurement | None = None,
        controller_config: ControllerConfig | None = None,
    ) -> None:
        self.plan, self.parts, self.geometry = plan, parts, geometry
        self.measurement = measurement
        self.robot = parts.robot
        self.dt_s = self.robot.control_period_s
        self.ultrasound = parts.ultrasound
        self.calibration = parts.calibration
        self.detection = parts.detection or make_detection(plan.imaging, parts.calibration)
        self.schedule = _load_schedule(plan.gains_file)
        self.model = ArmModel()
        self.controller = ForceMotionController(
            self.model, ContactModel.free(), controller_config or ControllerConfig(), solver=parts.solver
        )
        self.surface, self.sweep = geometry.surface, geometry.sweep
        self.safety_config = geometry.safety
        self.safety_config.validate_for_scan()  # refuses to run with any protection disabled
        self.failure_policy = QpFailurePolicy(max_hold_ticks=self.safety_config.watchdog.qp_fail_stop_ticks)
        self.guidance = LateralGuidance(0.0, self.sweep.start_y_mm)  # the start mark is S's origin: x = 0
        self.normal_correction = NormalCorrection(plan.friction_mu) if plan.correct_normal else None
        procedure = ScanProcedure(
            self.surface, self.sweep, self.guidance, plan.target_force_n, geometry.T_home, geometry.q_home_rad,
            ProcedureConfig(), self.normal_correction,
        )  # fmt: skip
        self.procedure: Any = parts.wrap_procedure(procedure) if parts.wrap_procedure else procedure
        self.monitor = SafetyMonitor(self.safety_config, sensor_period_s=self.robot.wrench_period_s)
        motion = self.safety_config.motion
        limits = FilterLimits.from_safety(
            self.safety_config, near_patient=False, ddq_max_rad_s2=(20.0,) * 6, dq_max_rad_s=(1.5,) * 6
        )
        self.command_filter = CommandFilter(limits, self.dt_s)
        self._near_cap, self._far_cap = motion.speed_near_patient_m_s, motion.speed_far_m_s
        self.poses = PoseHistory(capacity=max(round(POSE_HISTORY_S / self.dt_s), 16))
        self._pending: deque[PendingDetection] = deque()
        self._simulated_clock = self.ultrasound.clock == "simulated"
        self.imaging_error: str | None = None  # why the images stopped coming, once they have
        self.record = SweepRecord()
        self.safety_events: list[dict[str, Any]] = []
        self._event_last: dict[tuple[str, str], float] = {}
        self._event_repeats: dict[tuple[str, str], int] = {}
        self._reported_events: list[Any] = []
        self.verdict = Verdict.CONTINUE  # this tick's safety verdict, whether or not its events were reported
        self._stamps = array("d")  # per tick, the len(TICK_SECTIONS) + 1 perf_counter readings around the sections
        self._zero_samples: list[FloatArray] = []
        self._phase_seen = ScanPhase.HOME
        self.tracked_frames = parts.tracked_frames
        self._utc_minus_clock_s = 0.0  # the robot clock to UTC, for the tracked frames' stamps (set at start)
        self._published_state: str | None = None
        self._gain_buffer = self.schedule.buffer() if self.schedule is not None else None
        self._last_detection: DetectionResult | None = None
        self._last_observation: Observation | None = None
        self._force_last = np.zeros(0)
        self._time_s = 0.0
        self._started = False
        self._done = False
        self._link_alive = True

    @classmethod
    def prepared(cls, plan: ScanPlan, parts: ScanParts, controller_config: ControllerConfig | None = None) -> ScanJob:
        """Connect the robot, measure the back and plan the scan on it — the arm does not move — then build the
        job. Whatever is refused (``ScanPlanError``, ``SensingError``) leaves the robot disconnected and still."""
        robot = parts.robot
        robot.connect()
        try:
            obs = robot.get_observation()
            model = ArmModel()
            measurement = parts.surface.measure(arm_polyline(model, obs.q_rad))
            geometry = plan_geometry(plan, parts.region, measurement, model, obs.T_world_probe)
            return cls(plan, parts, geometry, measurement, controller_config)
        except BaseException:
            robot.disconnect()
            raise

    # --- set-up ---------------------------------------------------------------------------------------------

    def start(self) -> None:
        self.ultrasound.start()
        self.detection.start()
        obs = self.robot.get_observation()
        self._last_observation = obs
        self._time_s = obs.time_s
        self._utc_minus_clock_s = time.time() - obs.time_s
        self.monitor.start(obs.time_s)
        self._set_default_gains()
        self._warm_up(obs)
        self._started = True

    def _warm_up(self, obs: Observation) -> None:
        """Compile every numba kernel of the tick now, for both contact models, while the worker is in its set-up
        phase: a first compilation later (entering contact) holds the GIL for a second or two, which starves the
        threads that carry the worker's heartbeats. The robot is not commanded; controller state is reset after."""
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
        try:
            return self._step()
        except RobotError as error:
            if not self._started or self._done:
                raise
            return self._robot_failed(error)

    def _robot_failed(self, error: RobotError) -> JobTick:
        """The robot's own controller stopped it (e-stop, collision, a joint limit: ``XArmFaulted``), or its
        connection dropped: no lift-off can be sent. The scan ends ABORTED now with the reason as its stop record,
        and everything recorded so far is kept and reported like any stopped scan's."""
        reason = f"robot: {type(error).__name__}: {error}"
        self.procedure.abort_now(reason, self._time_s)
        event = {"time_s": self._time_s, "rule": Rule.ROBOT_FAULT.value, "verdict": "stop"}
        self.safety_events.append({**event, "value": None, "limit": None, "unit": "", "occurrences": 1})
        self._done = True
        with contextlib.suppress(RobotError):  # the connection is gone already: the images are closed first
            self.close()
        last = self._last_observation
        assert last is not None  # started: start() read one
        tick = self._tick(last, last.pressing_force_n, self.procedure.ref, None, ())
        message = JobSafetyEvent(Rule.ROBOT_FAULT.value, reason, {"verdict": "stop"})
        return replace(tick, safety_events=(message,))

    def _step(self) -> JobTick:
        pc = time.perf_counter
        t0 = pc()
        obs = self.robot.get_observation()
        t1 = pc()
        self._last_observation = obs
        self._time_s = obs.time_s
        self._safety(obs)
        if self.procedure.status.phase is ScanPhase.HOME:
            self._check_imaging_ready()
        t2 = pc()
        ref = self.procedure.step(obs, self.dt_s)
        if self.tracked_frames is not None and self.procedure.status.phase.value != self._published_state:
            self._published_state = self.procedure.status.phase.value
            self.tracked_frames.state(self._published_state, self._utc_minus_clock_s + obs.time_s)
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
            y_mm = status.sweep_y_mm
            if math.isfinite(y_mm) and not self.record.reached_y_mm >= y_mm:  # the max, from NaN (not yet swept)
                self.record.reached_y_mm = y_mm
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

    @property
    def time_s(self) -> float:
        """The robot clock at the last tick."""
        return self._time_s

    def close(self) -> None:
        if self._started:
            self._started = False  # once, even if a part's close raises (a robot whose connection is gone)
            if self.tracked_frames is not None:
                self.tracked_frames.state(self.procedure.status.phase.value, self._utc_minus_clock_s + self._time_s)
                self.tracked_frames.close()
            self.detection.close()
            self.ultrasound.close()
            self.robot.disconnect()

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
            if request is None or request.reason in SENSOR_RULES:
                # The F/T reading is what failed: the controlled stop plans on the commanded force alone.
                self.controller.plan_under_measured_force = False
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
        """The arm stays where it is until the ultrasound source and the detection have started; if either cannot,
        the scan ends there."""
        try:
            ready = self.imaging_error is None and self.ultrasound.ready() and self.detection.ready()
        except (SensingError, DetectionError) as error:
            self.imaging_error = str(error)
            self.procedure.cleared_to_start = False
            self.procedure.request_stop(f"imaging: {error}")
            return
        self.procedure.cleared_to_start = ready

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
        in_contact = self.procedure.status.contact_mode == "normal"
        near = in_contact or self.procedure.status.phase is ScanPhase.CONTACT
        # While the probe holds its force and the skin pushes it back, yielding along the probe axis away from the
        # patient has its own cap (a patient who moves towards the probe pushes it back faster than the near-patient
        # cap), as in the monitor. Not in the lift-off: there the retreat is the procedure's own force ramp, which
        # keeps the near cap (the exemption ending at the contact force mid-ramp braked a 12.6 mm/s retreat in one
        # tick, a 0.76 N jolt).
        holding = self.procedure.status.phase in (ScanPhase.CONTACT, ScanPhase.SWEEP)
        pushed_back = holding and in_contact and obs.pressing_force_n >= self.safety_config.motion.contact_force_n
        filtered = self.command_filter.apply(
            obs.q_rad,
            obs.dq_rad_s,
            action.ddq_rad_s2,
            self.model.state.J_world[:3],
            obs.p_world_probe_m,
            self._near_cap if near else self._far_cap,
            -obs.R_world_probe[:, 2] if pushed_back else None,
        )
        if filtered.limited:
            # Torque for the filtered acceleration: τ + M (q̈_f − q̈).
            tau = action.tau_nm + self.model.mass_matrix(obs.q_rad) @ (filtered.ddq_rad_s2 - action.ddq_rad_s2)
            action = Action(tau_nm=tau, ddq_rad_s2=filtered.ddq_rad_s2)
        return action

    def _imaging(self, obs: Observation) -> Frame | None:
        """Record the probe's pose; hand the images that arrived to the detection while pressing; apply the
        detections that are due.

        A source or a detection that fails is not asked again and is silence to the safety monitor, whose detector
        watchdog then holds and stops the scan; letting the error out of the tick would end the job without
        lift-off and retract."""
        self.poses.append(obs.time_s, obs.T_world_probe, obs.wrench_world)
        if self.imaging_error is not None:
            return None
        now_s = obs.time_s + self.dt_s  # the world has stepped: images up to now have arrived
        try:
            images = self.ultrasound.poll(now_s)
            if images and self.procedure.status.imaging:
                self._submit(images)
            return self._apply_due(now_s)
        except (SensingError, DetectionError) as error:
            self.imaging_error, self._pending = str(error), deque()
            return None

    def _submit(self, images: list[UltrasoundImage]) -> None:
        for image in images:
            self.detection.submit(image)
            if self._simulated_clock:
                self._pending.append(PendingDetection(image.seq, image.received_s + DETECTION_LATENCY_S))

    def _apply_due(self, now_s: float) -> Frame | None:
        frame = None
        if self._simulated_clock:
            while self._pending and self._pending[0].due_s <= now_s + 1e-9:
                frame = self._use_result(self.detection.result(self._pending.popleft().seq), now_s)
        else:
            for result in self.detection.poll():
                frame = self._use_result(result, now_s)
        return frame

    def _use_result(self, result: DetectionResult, now_s: float) -> Frame:
        self.monitor.detector_output(now_s)
        taken = self.poses.at(result.time_s - self.calibration.lag_s)  # where the probe was when it was taken
        T_world_probe = taken.T_world_probe
        T_scan_probe = self.surface.to_patient(T_world_probe)
        y_mm = 1e3 * T_scan_probe[1, 3]
        measurement = None
        if result.present:
            # The process is a point of the image plane (probe x, z): its lateral position in frame S, with the
            # probe's tilt in it (a probe tipped about its y axis sees a deep point shifted across the image).
            x_m, z_m = result.lateral_offset_mm / 1e3, result.depth_mm / 1e3
            measurement = 1e3 * (T_scan_probe[0, 3] + T_scan_probe[0, 0] * x_m + T_scan_probe[0, 2] * z_m)
        estimate = self.guidance.update(y_mm, measurement, result.confidence)
        self._last_detection = result
        in_sweep = self.procedure.status.phase is ScanPhase.SWEEP
        if in_sweep:
            self.record.frames += 1
            if result.present and result.confidence >= self.guidance.config.min_confidence:
                self.record.detected += 1
                self.record.detected_offset_mm.append(result.lateral_offset_mm)
            if result.truth is not None and result.truth.lateral_mm is not None:
                self.record.truth_offset_mm.append(result.truth.lateral_mm)
        taken_s = result.time_s - self.calibration.lag_s
        if self.tracked_frames is not None:
            T_reference_probe = T_world_probe.copy()  # the robot's base is the reference, in mm
            T_reference_probe[:3, 3] *= 1e3
            T_reference_image = T_reference_probe @ T_PROBE_STORED_IMAGE_MM
            self.tracked_frames.frame(
                result.image, T_reference_image, T_reference_probe, self._utc_minus_clock_s + taken_s
            )
        return Frame(
            time_s=taken_s,
            image=result.image,
            T_world_probe=T_world_probe,
            wrench_world=taken.wrench_world,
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
                    f"{e.rule.value}: {e.value:.4g} {e.unit} (limit {e.limit:.4g})",
                    # The numbers too: the console writes them as the rule states them ("0.01514 m/s (limit 0.015)").
                    {"verdict": e.verdict.name.lower(), "value": e.value, "limit": e.limit, "unit": e.unit},
                )
                for e in events
                if e.verdict >= Verdict.WARN
            )
            if events
            else (),
        )

    # --- result ---------------------------------------------------------------------------------------------

    def report(self) -> ScanReport:
        r = self.record
        force = np.asarray(r.force_error_n)
        detected = np.asarray(r.detected_offset_mm)
        truth = np.asarray(r.truth_offset_mm)
        status = self.procedure.status
        region = self.geometry.region
        return ScanReport(
            state=status.phase.value,
            stop_reason=self.procedure.abort_reason,
            force=ForceSummary(
                target_n=self.plan.target_force_n,
                rms_error_n=float(np.sqrt(np.mean(force**2))) if force.size else None,
                max_abs_error_n=float(np.max(np.abs(force))) if force.size else None,
            ),
            tracking=TrackingSummary(
                lateral_rms_mm=float(np.sqrt(np.mean(detected**2))) if detected.size else None,
                lateral_rms_truth_mm=float(np.sqrt(np.mean(truth**2))) if truth.size else None,
                detection_rate=r.detected / r.frames if r.frames else 0.0,
            ),
            frames=r.frames,
            durations=Durations(sweep_s=r.ended_s - r.started_s if r.frames else 0.0, total_s=self._time_s),
            transitions=[TransitionRecord(**t.__dict__) for t in status.transitions],
            safety_events=[SafetyEventRecord(**e) for e in self.safety_events],
            qp_failures=r.qp_failures,
            sweep=SweepSummary(
                start_y_mm=self.sweep.start_y_mm, end_y_mm=self.sweep.end_y_mm, speed_mm_s=self.sweep.speed_mm_s
            ),
            tick_sections_median_us={k: float(np.median(v)) for k, v in self.sections.items()},
            region=RegionRecord(
                start_world_m=region.start_world_m,
                end_world_m=region.end_world_m,
                start_level=region.start_level,
                end_level=region.end_level,
                marked_by=region.marked_by,
                T_world_scan=np.round(self.geometry.T_world_scan, 6).tolist(),
            ),
            sensing=self._sensing_summary(),
        )

    def _sensing_summary(self) -> SensingSummary:
        stats = self.ultrasound.stats()
        c, back = self.calibration, self.geometry.back
        return SensingSummary(
            camera=self.measurement.camera if self.measurement is not None else "",
            surface_points=back.points,
            surface_fit_rms_mm=round(back.residual_rms_mm, 3),
            ultrasound_source=self.ultrasound.name,
            ultrasound_frames=stats.frames,
            ultrasound_rate_hz=round(stats.rate_hz, 2),
            ultrasound_latency_ms=stats.latency_ms_median,
            probe_calibration_version=c.version,
            image_lag_s=c.lag_s,
            pixel_spacing_mm=(c.spacing_lateral_mm, c.spacing_axial_mm),
            normal_correction_deg=round(self.normal_correction.angle_deg, 2) if self.normal_correction else None,
        )

    def result(self) -> dict[str, Any]:
        return self.report().to_json()


def _load_schedule(gains_file: Path | None) -> Any:
    if gains_file is None:
        return None
    from controller.impedance.errors import ImpedanceError
    from controller.impedance.gains_file import load_schedule

    try:
        return load_schedule(Path(gains_file))
    except (ImpedanceError, OSError, ValueError) as error:
        raise ScanPlanError(f"gains_file={gains_file}: {error}") from error
