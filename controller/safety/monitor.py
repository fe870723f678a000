"""The rule engine the worker runs every control tick, before the command is sent.

Every tick: ``decision = monitor.check(obs)``; the worker sends the planned command only if
``decision.may_move``, holds on HOLD, and on STOP executes ``decision.stop`` (controlled stop, lift-off along
the probe axis, retract). A STOP latches: every later tick answers STOP until ``acknowledge(by=...)``.

All times are on the worker's clock, the one ``Observation.time_s`` uses; the worker stamps heartbeats,
detector outputs and QP results with the time of the tick they arrive in.

The tick path works on Python floats (no NumPy calls on 3- and 6-vectors, which cost a microsecond each) and
allocates nothing when every rule is quiet: it returns the shared ``CONTINUE_DECISION``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt

from controller.errors import SafetyConfigError
from controller.robots.base import Observation
from controller.safety.config import SafetyConfig
from controller.safety.events import (
    CONTINUE_DECISION,
    Phase,
    Rule,
    SafetyDecision,
    SafetyEvent,
    StopRequest,
    Verdict,
)
from controller.safety.window import WindowedDifference, WindowedDisplacement


class SafetyMonitor:
    """Checks every rule of ``SafetyConfig`` on each observation and latches stops until acknowledged."""

    def __init__(self, config: SafetyConfig, *, sensor_period_s: float = 1e-3, log_size: int = 10_000) -> None:
        """``sensor_period_s``: the F/T sensor's nominal sample period (``Robot.wrench_period_s``; the simulated
        sensor samples every 1 kHz tick), which the stale-sensor rule counts in."""
        if not (sensor_period_s > 0 and math.isfinite(sensor_period_s)):
            raise SafetyConfigError(f"sensor_period_s={sensor_period_s!r} must be a positive period in seconds")
        self.config = config
        self.sensor_period_s = sensor_period_s
        # a tolerance of 1 µs: three 1 ms periods summed on the worker's float clock may come to 2.9999999 ms
        self._stale_after_s = config.sensor.stale_periods * sensor_period_s - 1e-6
        self._force_rate = WindowedDifference(config.force.rate_window_s)
        self._speed = WindowedDisplacement(config.motion.speed_window_s)
        self._log: deque[SafetyEvent] = deque(maxlen=log_size)
        self._active: dict[Rule, Verdict] = {}
        self._latched: SafetyDecision | None = None
        self._tick = 0
        self._phase = Phase.IDLE
        self._retract_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
        self._joint_bounds: list[tuple[float, float]] = [
            (lo + config.motion.joint_margin_rad, hi - config.motion.joint_margin_rad)
            for lo, hi in config.motion.joint_limits_rad
        ]
        self.start(0.0)
        self._started = False

    # ----- lifecycle -----

    def start(self, time_s: float, phase: Phase = Phase.IDLE) -> None:
        """Arm the monitor for a new scan: watchdog clocks start now, the zero check must be redone."""
        self._started = True
        self._phase = phase
        self._last_heartbeat_s = time_s
        self._last_detector_s = time_s
        self._qp_failures = 0
        self._prev_seq: int | None = None
        self._last_sample_s = time_s
        self._zero_checked = False
        self._force_rate.clear()
        self._speed.clear()

    def set_phase(self, phase: Phase, time_s: float) -> None:
        """The scan moved to ``phase``; entering a sweep restarts the detector watchdog."""
        if phase is Phase.SWEEP and self._phase is not Phase.SWEEP:
            self._last_detector_s = time_s
        self._phase = phase

    @property
    def phase(self) -> Phase:
        return self._phase

    # ----- inputs besides the observation -----

    def heartbeat(self, time_s: float) -> None:
        """The backend is alive (a heartbeat message arrived in the tick at ``time_s``)."""
        self._last_heartbeat_s = time_s

    def detector_output(self, time_s: float) -> None:
        """The detector delivered a result for a new ultrasound frame."""
        self._last_detector_s = time_s

    def note_qp(self, ok: bool, time_s: float) -> SafetyDecision:
        """Record this tick's QP result; answer HOLD after ``qp_fail_hold_ticks`` failures, STOP after the stop count.

        The worker calls it right after the solve, so a failed solve is held in the same tick.
        """
        if self._latched is not None:
            return self._latched
        self._qp_failures = 0 if ok else self._qp_failures + 1
        wd = self.config.watchdog
        if not wd.enabled or self._qp_failures < wd.qp_fail_hold_ticks:
            return CONTINUE_DECISION
        verdict = Verdict.STOP if self._qp_failures >= wd.qp_fail_stop_ticks else Verdict.HOLD
        limit = wd.qp_fail_stop_ticks if verdict is Verdict.STOP else wd.qp_fail_hold_ticks
        event = SafetyEvent(
            Rule.QP_FAILURE, verdict, float(self._qp_failures), float(limit), "ticks", time_s, self._tick
        )
        return self._decide([event], time_s)

    def zero_check(self, wrench_world_free_air: npt.ArrayLike, time_s: float) -> SafetyDecision:
        """Check the zeroed sensor in free air before contact: (k, 6) or (6,) samples [N, N·m].

        A mean reading above the bias limits means the bias drifted since zeroing: STOP (latched), re-zero.
        """
        samples = np.atleast_2d(np.asarray(wrench_world_free_air, dtype=float))
        if samples.shape[1] != 6:
            raise SafetyConfigError(f"zero_check needs (k, 6) wrench samples, got shape {samples.shape}")
        mean = samples.mean(axis=0)
        sensor = self.config.sensor
        events: list[SafetyEvent] = []
        if not np.all(np.isfinite(mean)):
            events.append(
                SafetyEvent(Rule.SENSOR_NONFINITE, Verdict.STOP, math.nan, 0.0, "", time_s, self._tick, "zero check")
            )
        else:
            f_n = float(np.linalg.norm(mean[:3]))
            t_nm = float(np.linalg.norm(mean[3:]))
            if f_n > sensor.max_bias_force_n:
                events.append(
                    SafetyEvent(Rule.SENSOR_BIAS, Verdict.STOP, f_n, sensor.max_bias_force_n, "N", time_s, self._tick)
                )
            if t_nm > sensor.max_bias_torque_nm:
                events.append(
                    SafetyEvent(
                        Rule.SENSOR_BIAS, Verdict.STOP, t_nm, sensor.max_bias_torque_nm, "N·m", time_s, self._tick
                    )
                )
        if not events:
            self._zero_checked = True
            return CONTINUE_DECISION
        return self._decide(events, time_s)

    # ----- latch -----

    @property
    def latched(self) -> bool:
        return self._latched is not None

    @property
    def stop_request(self) -> StopRequest | None:
        return None if self._latched is None else self._latched.stop

    def acknowledge(self, by: str, time_s: float) -> None:
        """A person releases the latched stop. Nothing restarts by itself: the next scan calls ``start``."""
        if not isinstance(by, str) or not by.strip():
            raise SafetyConfigError(f"acknowledge needs the name of the person acknowledging, got by={by!r}")
        if self._latched is None:
            return
        stop = self._latched.stop
        reason = stop.reason.value if stop is not None else "?"
        self._log.append(
            SafetyEvent(
                Rule.ACKNOWLEDGED, Verdict.CONTINUE, 0.0, 0.0, "", time_s, self._tick, f"by={by.strip()}; stop={reason}"
            )
        )
        self._latched = None
        self._active.clear()
        self.start(time_s, Phase.IDLE)

    def pop_events(self) -> list[SafetyEvent]:
        """Events since the last call, for the worker to persist: each rule's entry into (or rise in) severity."""
        out = list(self._log)
        self._log.clear()
        return out

    # ----- the tick -----

    def check(self, obs: Observation) -> SafetyDecision:
        """Evaluate every rule on this tick's observation. Cheap: a few microseconds when all is quiet."""
        self._tick += 1
        if self._latched is not None:
            return self._latched
        cfg = self.config
        t = obs.time_s
        tick = self._tick
        if not self._started:  # clocks start at the first tick if the worker did not call ``start``
            self._last_heartbeat_s = self._last_detector_s = t
            self._started = True
        events: list[SafetyEvent] = []

        r0, r1, r2, _ = obs.T_world_probe.tolist()
        q = obs.q_rad.tolist()
        dq = obs.dq_rad_s.tolist()
        state_sum = sum(r0) + sum(r1) + sum(r2) + sum(q) + sum(dq)
        state_ok = state_sum - state_sum == 0.0  # False for any NaN or inf
        if state_ok:
            self._retract_axis = (-r0[2], -r1[2], -r2[2])
        elif cfg.sensor.enabled or cfg.motion.enabled:
            events.append(SafetyEvent(Rule.STATE_NONFINITE, Verdict.STOP, math.nan, 0.0, "", t, tick))

        fx, fy, fz, tx, ty, tz = obs.wrench_world.tolist()
        wrench_sum = fx + fy + fz + tx + ty + tz
        wrench_ok = wrench_sum - wrench_sum == 0.0
        force_n = math.sqrt(fx * fx + fy * fy + fz * fz) if wrench_ok else math.nan

        new_sample = obs.wrench_seq != self._prev_seq
        if new_sample:
            self._last_sample_s = t
        self._prev_seq = obs.wrench_seq

        if cfg.sensor.enabled:
            self._check_sensor(events, t, tick, wrench_ok, force_n, tx, ty, tz)
        if wrench_ok:
            if cfg.force.enabled:
                self._check_force(events, t, tick, force_n, new_sample)
            if cfg.torque.enabled and state_ok:
                self._check_torque(events, t, tick, r0, r1, r2, tx, ty, tz)
        if cfg.motion.enabled and state_ok:
            ax, ay, az = self._retract_axis
            pressing_n = fx * ax + fy * ay + fz * az if wrench_ok else 0.0
            self._check_motion(events, t, tick, r0[3], r1[3], r2[3], q, force_n if wrench_ok else 0.0, pressing_n)
        if cfg.watchdog.enabled:
            self._check_watchdogs(events, t, tick)

        if not events:
            if self._active:
                self._active.clear()
            return CONTINUE_DECISION
        return self._decide(events, t)

    # ----- rules -----

    def _check_sensor(
        self,
        events: list[SafetyEvent],
        t: float,
        tick: int,
        wrench_ok: bool,
        force_n: float,
        tx: float,
        ty: float,
        tz: float,
    ) -> None:
        s = self.config.sensor
        if not wrench_ok:
            events.append(SafetyEvent(Rule.SENSOR_NONFINITE, Verdict.STOP, math.nan, 0.0, "", t, tick))
        age_s = t - self._last_sample_s
        if age_s >= self._stale_after_s:
            limit_s = s.stale_periods * self.sensor_period_s
            events.append(SafetyEvent(Rule.SENSOR_STALE, Verdict.STOP, age_s, limit_s, "s", t, tick))
        if wrench_ok:
            if force_n >= s.saturation_force_n:
                events.append(
                    SafetyEvent(Rule.SENSOR_SATURATED, Verdict.STOP, force_n, s.saturation_force_n, "N", t, tick)
                )
            torque_nm = math.sqrt(tx * tx + ty * ty + tz * tz)
            if torque_nm >= s.saturation_torque_nm:
                events.append(
                    SafetyEvent(Rule.SENSOR_SATURATED, Verdict.STOP, torque_nm, s.saturation_torque_nm, "N·m", t, tick)
                )
        if s.zero_check_required and self._phase.in_contact and not self._zero_checked:
            events.append(
                SafetyEvent(Rule.ZERO_CHECK_MISSING, Verdict.STOP, 0.0, 1.0, "", t, tick, "contact before zero check")
            )

    def _check_force(self, events: list[SafetyEvent], t: float, tick: int, force_n: float, new_sample: bool) -> None:
        f = self.config.force
        if force_n >= f.stop_n:
            events.append(SafetyEvent(Rule.FORCE, Verdict.STOP, force_n, f.stop_n, "N", t, tick))
        elif force_n >= f.warn_n:
            events.append(SafetyEvent(Rule.FORCE, Verdict.WARN, force_n, f.warn_n, "N", t, tick))
        if f.rate_enabled and new_sample:
            rate = self._force_rate.push(t, force_n)
            if rate is not None and rate >= f.max_rise_rate_n_s:
                events.append(SafetyEvent(Rule.FORCE_RATE, Verdict.STOP, rate, f.max_rise_rate_n_s, "N/s", t, tick))

    def _check_torque(
        self,
        events: list[SafetyEvent],
        t: float,
        tick: int,
        r0: list[float],
        r1: list[float],
        r2: list[float],
        tx: float,
        ty: float,
        tz: float,
    ) -> None:
        # Torque in probe axes: R_world_probe^T @ tau_world.
        px = r0[0] * tx + r1[0] * ty + r2[0] * tz
        py = r0[1] * tx + r1[1] * ty + r2[1] * tz
        pz = r0[2] * tx + r1[2] * ty + r2[2] * tz
        lim = self.config.torque
        tilt = math.sqrt(px * px + py * py)
        twist = abs(pz)
        if tilt >= lim.stop_tilt_nm:
            events.append(SafetyEvent(Rule.TORQUE_TILT, Verdict.STOP, tilt, lim.stop_tilt_nm, "N·m", t, tick))
        elif tilt >= lim.warn_tilt_nm:
            events.append(SafetyEvent(Rule.TORQUE_TILT, Verdict.WARN, tilt, lim.warn_tilt_nm, "N·m", t, tick))
        if twist >= lim.stop_twist_nm:
            events.append(SafetyEvent(Rule.TORQUE_TWIST, Verdict.STOP, twist, lim.stop_twist_nm, "N·m", t, tick))
        elif twist >= lim.warn_twist_nm:
            events.append(SafetyEvent(Rule.TORQUE_TWIST, Verdict.WARN, twist, lim.warn_twist_nm, "N·m", t, tick))

    def _check_motion(
        self,
        events: list[SafetyEvent],
        t: float,
        tick: int,
        x: float,
        y: float,
        z: float,
        q: list[float],
        force_n: float,
        pressing_n: float,
    ) -> None:
        """Workspace, joint range and probe speed. ``pressing_n``: the measured force along the probe's outward
        axis [N] (the skin pushing the probe back)."""
        m = self.config.motion
        box = m.workspace
        if not box.contains((x, y, z)):
            events.append(SafetyEvent(Rule.WORKSPACE, Verdict.STOP, 0.0, 0.0, "m", t, tick, _outside(box, x, y, z)))
        for j, (qj, (lo, hi)) in enumerate(zip(q, self._joint_bounds, strict=False)):
            if qj < lo:
                events.append(SafetyEvent(Rule.JOINT_LIMIT, Verdict.STOP, qj, lo, "rad", t, tick, f"joint {j + 1}"))
            elif qj > hi:
                events.append(SafetyEvent(Rule.JOINT_LIMIT, Verdict.STOP, qj, hi, "rad", t, tick, f"joint {j + 1}"))
        moved = self._speed.push_displacement(t, x, y, z)
        if moved is None:
            return
        dx, dy, dz, dt = moved
        near = self._phase.in_contact or force_n >= m.contact_force_n or m.near_patient.contains((x, y, z))
        if near and pressing_n >= m.contact_force_n:
            # The skin pushes the probe back along its axis: motion along that axis away from the patient is a
            # compliant retreat and has its own cap; across the axis and towards the patient the near cap holds.
            ax, ay, az = self._retract_axis
            along = dx * ax + dy * ay + dz * az
            if along > 0.0:
                dx, dy, dz = dx - along * ax, dy - along * ay, dz - along * az
                self._check_speed(events, t, tick, along / dt, m.speed_retreat_m_s, "retreat along the probe axis")
        cap = m.speed_near_patient_m_s if near else m.speed_far_m_s
        self._check_speed(events, t, tick, math.sqrt(dx * dx + dy * dy + dz * dz) / dt, cap, "")

    def _check_speed(
        self, events: list[SafetyEvent], t: float, tick: int, speed: float, cap: float, detail: str
    ) -> None:
        factor = self.config.motion.speed_stop_factor
        if speed > cap * factor:
            events.append(SafetyEvent(Rule.PROBE_SPEED, Verdict.STOP, speed, cap * factor, "m/s", t, tick, detail))
        elif speed > cap:
            events.append(SafetyEvent(Rule.PROBE_SPEED, Verdict.WARN, speed, cap, "m/s", t, tick, detail))

    def _check_watchdogs(self, events: list[SafetyEvent], t: float, tick: int) -> None:
        w = self.config.watchdog
        silence = t - self._last_heartbeat_s
        if silence > w.heartbeat_timeout_s:
            events.append(SafetyEvent(Rule.HEARTBEAT, Verdict.STOP, silence, w.heartbeat_timeout_s, "s", t, tick))
        if self._phase is Phase.SWEEP:
            quiet = t - self._last_detector_s
            if quiet > w.detector_stop_after_s:
                events.append(SafetyEvent(Rule.DETECTOR, Verdict.STOP, quiet, w.detector_stop_after_s, "s", t, tick))
            elif quiet > w.detector_hold_after_s:
                events.append(SafetyEvent(Rule.DETECTOR, Verdict.HOLD, quiet, w.detector_hold_after_s, "s", t, tick))
        if self._qp_failures >= w.qp_fail_stop_ticks:
            events.append(
                SafetyEvent(
                    Rule.QP_FAILURE,
                    Verdict.STOP,
                    float(self._qp_failures),
                    float(w.qp_fail_stop_ticks),
                    "ticks",
                    t,
                    tick,
                )
            )
        elif self._qp_failures >= w.qp_fail_hold_ticks:
            events.append(
                SafetyEvent(
                    Rule.QP_FAILURE,
                    Verdict.HOLD,
                    float(self._qp_failures),
                    float(w.qp_fail_hold_ticks),
                    "ticks",
                    t,
                    tick,
                )
            )

    # ----- verdict -----

    def _decide(self, events: list[SafetyEvent], t: float) -> SafetyDecision:
        verdict = max(e.verdict for e in events)
        seen: dict[Rule, Verdict] = {}
        for e in events:
            if e.verdict > seen.get(e.rule, Verdict.CONTINUE):
                seen[e.rule] = e.verdict
                if e.verdict > self._active.get(e.rule, Verdict.CONTINUE):
                    self._log.append(e)
        self._active = seen
        if verdict is not Verdict.STOP:
            return SafetyDecision(verdict, tuple(events))
        first = next(e for e in events if e.verdict is Verdict.STOP)
        r = self.config.retract
        stop = StopRequest(
            reason=first.rule,
            detail=_describe(first),
            time_s=t,
            tick=first.tick,
            retract_direction_world=self._retract_axis,
            lift_off_m=r.lift_off_m,
            retract_m=r.retract_m,
            max_speed_m_s=r.max_speed_m_s,
            max_decel_m_s2=r.max_decel_m_s2,
        )
        self._latched = SafetyDecision(Verdict.STOP, tuple(events), stop)
        return self._latched


def _describe(e: SafetyEvent) -> str:
    where = f" ({e.detail})" if e.detail else ""
    return f"{e.rule.value}: {e.value:.4g} {e.unit} against limit {e.limit:.4g} {e.unit}{where}".strip()


def _outside(box: object, x: float, y: float, z: float) -> str:
    return f"probe tip at ({x:.4f}, {y:.4f}, {z:.4f}) m is outside the workspace box {box}"
