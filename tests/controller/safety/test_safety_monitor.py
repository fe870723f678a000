from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from safety_helpers import P_START_M, Q_HOME, make_obs, pressing

from controller.errors import SafetyConfigError
from controller.safety import (
    CONTINUE_DECISION,
    ForceLimits,
    Phase,
    Rule,
    SafetyConfig,
    SafetyMonitor,
    Verdict,
)

DT = 1e-3


class Ticker:
    """Drives a monitor at 1 kHz with a fresh F/T sample and a backend heartbeat every tick."""

    def __init__(self, monitor: SafetyMonitor, t0: float = 0.0) -> None:
        self.monitor, self.t, self.seq = monitor, t0, 0
        monitor.start(t0)

    def tick(self, *, new_sample: bool = True, heartbeat: bool = True, **obs_kwargs: object):  # type: ignore[no-untyped-def]
        self.t += DT
        if new_sample:
            self.seq += 1
        if heartbeat:
            self.monitor.heartbeat(self.t)
        return self.monitor.check(make_obs(self.t, self.seq, **obs_kwargs))  # type: ignore[arg-type]


@pytest.fixture
def ticker() -> Ticker:
    return Ticker(SafetyMonitor(SafetyConfig()))


def rules(decision) -> set[Rule]:  # type: ignore[no-untyped-def]
    return {e.rule for e in decision.events}


def test_quiet_tick_returns_the_shared_continue(ticker: Ticker) -> None:
    for _ in range(50):
        assert ticker.tick(wrench=pressing(5.0)) is CONTINUE_DECISION


def test_force_warns_at_18_and_stops_at_25_in_the_same_tick(ticker: Ticker) -> None:
    ticker.tick(wrench=pressing(5.0))
    warn = ticker.tick(wrench=pressing(18.5))
    assert warn.verdict is Verdict.WARN and rules(warn) == {Rule.FORCE}
    assert warn.may_move
    stop = ticker.tick(wrench=pressing(25.2))
    assert stop.verdict is Verdict.STOP and not stop.may_move
    assert stop.stop is not None and stop.stop.reason is Rule.FORCE
    assert stop.stop.tick == stop.events[0].tick
    # Lift off against the probe axis (the probe presses along world +x).
    np.testing.assert_allclose(stop.stop.retract_direction_world, (-1.0, 0.0, 0.0))
    event = next(e for e in stop.events if e.rule is Rule.FORCE)
    assert event.value == pytest.approx(25.2) and event.limit == 25.0


def test_stop_latches_until_a_person_acknowledges(ticker: Ticker) -> None:
    ticker.tick(wrench=pressing(26.0))
    for _ in range(20):
        assert ticker.tick(wrench=pressing(2.0)).verdict is Verdict.STOP
    with pytest.raises(SafetyConfigError, match="name of the person"):
        ticker.monitor.acknowledge(by="  ", time_s=ticker.t)
    assert ticker.monitor.latched
    ticker.monitor.acknowledge(by="dr. lee", time_s=ticker.t)
    assert not ticker.monitor.latched
    assert ticker.tick(wrench=pressing(2.0)).verdict is Verdict.CONTINUE
    log = ticker.monitor.pop_events()
    assert [e.rule for e in log] == [Rule.FORCE, Rule.ACKNOWLEDGED]
    assert "dr. lee" in log[-1].detail


def test_force_rate_stops_a_fast_rise_below_the_force_limit(ticker: Ticker) -> None:
    # 400 N/s: 4 N in the 10 ms window, long before 25 N.
    decision = CONTINUE_DECISION
    for k in range(40):
        decision = ticker.tick(wrench=pressing(2.0 + 0.4 * k))
        if decision.verdict is Verdict.STOP:
            break
    assert decision.stop is not None and decision.stop.reason is Rule.FORCE_RATE
    assert 2.0 + 0.4 * k < 10.0


def test_force_rate_lets_a_slow_rise_pass(ticker: Ticker) -> None:
    for k in range(300):  # 50 N/s up to 17 N
        assert ticker.tick(wrench=pressing(2.0 + 0.05 * k)).verdict is Verdict.CONTINUE


def test_torque_is_judged_in_probe_axes(ticker: Ticker) -> None:
    # World x is the probe axis here, so a torque about world x twists the probe...
    twist = ticker.tick(wrench=(-5.0, 0.0, 0.0, 0.6, 0.0, 0.0))
    assert twist.stop is not None and twist.stop.reason is Rule.TORQUE_TWIST
    # ...and one about world y tilts it.
    other = Ticker(SafetyMonitor(SafetyConfig()))
    tilt = other.tick(wrench=(-5.0, 0.0, 0.0, 0.0, 1.2, 0.0))
    assert tilt.verdict is Verdict.WARN and rules(tilt) == {Rule.TORQUE_TILT}


def test_stale_sensor_stops_on_the_third_tick_without_a_sample(ticker: Ticker) -> None:
    ticker.tick(wrench=pressing(5.0))
    verdicts = [ticker.tick(new_sample=False, wrench=pressing(5.0)).verdict for _ in range(3)]
    assert verdicts == [Verdict.CONTINUE, Verdict.CONTINUE, Verdict.STOP]
    assert ticker.monitor.stop_request is not None
    assert ticker.monitor.stop_request.reason is Rule.SENSOR_STALE


def _slow_sensor_run(arrivals: list[bool]) -> list[Verdict]:
    """A 200 Hz loop over a 100 Hz sensor (the xArm with its FT300): ``arrivals`` says per tick whether a sample
    came."""
    monitor = SafetyMonitor(SafetyConfig(), sensor_period_s=0.010)
    monitor.start(0.0)
    t, seq, verdicts = 0.0, 0, []
    for arrived in arrivals:
        t += 0.005
        seq += arrived
        monitor.heartbeat(t)
        verdicts.append(monitor.check(make_obs(t, seq, wrench=pressing(5.0))).verdict)  # type: ignore[arg-type]
    return verdicts


def test_a_sensor_slower_than_the_loop_is_not_stale_between_its_samples_nor_for_one_late_frame() -> None:
    every_other = [True, False] * 20
    late_frame = [True, False] * 5 + [False, False] + [True, False] * 5  # one frame 10 ms late: 20 ms between two
    assert set(_slow_sensor_run(every_other)) == {Verdict.CONTINUE}
    assert set(_slow_sensor_run(late_frame)) == {Verdict.CONTINUE}


def test_a_sensor_slower_than_the_loop_is_stale_after_three_of_its_periods() -> None:
    verdicts = _slow_sensor_run([True, False] * 5 + [False] * 10)
    last_sample = 8  # tick 8 (t = 45 ms); three 10 ms periods later, six 5 ms ticks on, it is stale
    assert verdicts[: last_sample + 6] == [Verdict.CONTINUE] * (last_sample + 6)
    assert verdicts[last_sample + 6] is Verdict.STOP


def test_the_sensor_period_must_be_a_period() -> None:
    for bad in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(SafetyConfigError, match="sensor_period_s"):
            SafetyMonitor(SafetyConfig(), sensor_period_s=bad)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_wrench_stops_at_once(ticker: Ticker, bad: float) -> None:
    ticker.tick(wrench=pressing(5.0))
    decision = ticker.tick(wrench=(-5.0, bad, 0.0, 0.0, 0.0, 0.0))
    assert decision.stop is not None and decision.stop.reason is Rule.SENSOR_NONFINITE


def test_nonfinite_state_stops_and_retracts_along_the_last_good_axis(ticker: Ticker) -> None:
    ticker.tick(wrench=pressing(5.0))
    q = Q_HOME.copy()
    q[2] = math.nan
    decision = ticker.tick(wrench=pressing(5.0), q=q)
    assert decision.stop is not None and decision.stop.reason is Rule.STATE_NONFINITE
    np.testing.assert_allclose(decision.stop.retract_direction_world, (-1.0, 0.0, 0.0))


def test_saturated_sensor_stops(ticker: Ticker) -> None:
    decision = ticker.tick(wrench=(0.0, 0.0, 290.0, 0.0, 0.0, 0.0))
    assert decision.stop is not None and decision.stop.reason is Rule.SENSOR_SATURATED
    other = Ticker(SafetyMonitor(SafetyConfig()))
    decision = other.tick(wrench=(-1.0, 0.0, 0.0, 29.0, 0.0, 0.0))
    assert Rule.SENSOR_SATURATED in rules(decision)


def test_contact_needs_a_passed_zero_check(ticker: Ticker) -> None:
    ticker.monitor.set_phase(Phase.CONTACT, ticker.t)
    decision = ticker.tick(wrench=pressing(3.0))
    assert decision.stop is not None and decision.stop.reason is Rule.ZERO_CHECK_MISSING

    fresh = Ticker(SafetyMonitor(SafetyConfig()))
    assert fresh.monitor.zero_check(np.tile([0.3, -0.2, 0.1, 0.01, 0.0, -0.01], (20, 1)), fresh.t) is CONTINUE_DECISION
    fresh.monitor.set_phase(Phase.CONTACT, fresh.t)
    assert fresh.tick(wrench=pressing(3.0)).verdict is Verdict.CONTINUE


def test_bias_drift_fails_the_zero_check() -> None:
    monitor = SafetyMonitor(SafetyConfig())
    drifted = np.tile([1.5, 0.0, 0.0, 0.0, 0.0, 0.0], (20, 1))
    decision = monitor.zero_check(drifted, 0.0)
    assert decision.stop is not None and decision.stop.reason is Rule.SENSOR_BIAS
    assert decision.events[0].value == pytest.approx(1.5)
    assert monitor.latched


def test_probe_speed_near_the_patient_warns_then_stops(ticker: Ticker) -> None:
    def run(speed_m_s: float) -> set[Verdict]:
        t = Ticker(SafetyMonitor(SafetyConfig()))
        seen = set()
        for k in range(60):
            p = P_START_M + np.array([0.0, 0.0, speed_m_s * DT * k])
            seen.add(t.tick(wrench=pressing(5.0), p_m=p).verdict)
        return seen

    assert run(0.008) == {Verdict.CONTINUE}
    assert Verdict.WARN in run(0.012) and Verdict.STOP not in run(0.012)
    assert Verdict.STOP in run(0.020)


def _verdicts_moving(velocity_m_s: np.ndarray, force_n: float) -> set[Verdict]:
    t = Ticker(SafetyMonitor(SafetyConfig()))
    seen = set()
    for k in range(60):
        seen.add(t.tick(wrench=pressing(force_n), p_m=P_START_M + velocity_m_s * DT * k).verdict)
    return seen


OUT_OF_THE_PATIENT = np.array([-1.0, 0.0, 0.0])  # the probe presses along world +x
ACROSS_THE_AXIS = np.array([0.0, 0.0, 1.0])


def test_a_retreat_along_the_probe_axis_while_pressed_has_its_own_cap() -> None:
    """Pushed back by the skin (a patient moving towards the probe), the probe yielding along its axis away from the
    patient is held to the retreat cap (50 mm/s, stop at 75 mm/s), not the near-patient cap."""
    retreat = SafetyConfig().motion.speed_retreat_m_s
    assert _verdicts_moving(0.035 * OUT_OF_THE_PATIENT, 9.0) == {Verdict.CONTINUE}  # the 8 mm in 0.4 s
    assert Verdict.WARN in _verdicts_moving(1.2 * retreat * OUT_OF_THE_PATIENT, 9.0)
    assert Verdict.STOP not in _verdicts_moving(1.2 * retreat * OUT_OF_THE_PATIENT, 9.0)
    assert Verdict.STOP in _verdicts_moving(1.6 * retreat * OUT_OF_THE_PATIENT, 9.0)


def test_across_the_axis_and_towards_the_patient_the_near_cap_holds_while_retreating() -> None:
    # A retreat does not buy speed across the axis: 35 mm/s out plus 20 mm/s across stops on the across part.
    assert Verdict.STOP in _verdicts_moving(0.035 * OUT_OF_THE_PATIENT + 0.020 * ACROSS_THE_AXIS, 9.0)
    assert Verdict.WARN in _verdicts_moving(0.035 * OUT_OF_THE_PATIENT + 0.012 * ACROSS_THE_AXIS, 9.0)
    assert Verdict.STOP in _verdicts_moving(-0.020 * OUT_OF_THE_PATIENT, 9.0)  # into the patient


def test_a_retreat_without_the_skin_pushing_back_keeps_the_near_cap() -> None:
    # Near the patient (in the slow zone) but not pressed (under the 1 N contact force): it yields to nothing.
    assert Verdict.STOP in _verdicts_moving(0.035 * OUT_OF_THE_PATIENT, 0.5)


def test_far_from_the_patient_the_far_cap_applies() -> None:
    t = Ticker(SafetyMonitor(SafetyConfig()))
    for k in range(60):  # 100 mm/s, 200 mm in front of the surface, no contact
        p = np.array([0.40, 0.0, 0.5 + 0.1 * DT * k])
        assert t.tick(p_m=p).verdict is Verdict.CONTINUE


def test_joint_limit_margin_and_workspace_stop() -> None:
    t = Ticker(SafetyMonitor(SafetyConfig()))
    q = Q_HOME.copy()
    q[1] = 2.06  # xArm 6 joint 2 reaches 2.094 rad; the 0.05 rad margin stops at 2.044
    decision = t.tick(q=q)
    assert decision.stop is not None and decision.stop.reason is Rule.JOINT_LIMIT
    assert "joint 2" in decision.stop.detail

    t = Ticker(SafetyMonitor(SafetyConfig()))
    decision = t.tick(p_m=(0.60, 0.35, 0.6))
    assert decision.stop is not None and decision.stop.reason is Rule.WORKSPACE


def test_heartbeat_silence_stops_after_200_ms(ticker: Ticker) -> None:
    ticker.tick()
    silent_since = ticker.t
    decision = CONTINUE_DECISION
    while decision.verdict is not Verdict.STOP:
        decision = ticker.tick(heartbeat=False)
    assert decision.stop is not None and decision.stop.reason is Rule.HEARTBEAT
    assert 0.200 < ticker.t - silent_since <= 0.200 + 1.5 * DT


def test_detector_silence_during_a_sweep_holds_then_stops(ticker: Ticker) -> None:
    ticker.monitor.zero_check(np.zeros(6), ticker.t)
    ticker.monitor.set_phase(Phase.SWEEP, ticker.t)
    verdicts = [ticker.tick(wrench=pressing(5.0)).verdict for _ in range(1100)]
    # verdicts[k] is the tick at (k + 1) ms after the sweep began.
    hold_s, stop_s = (verdicts.index(Verdict.HOLD) + 1) * DT, (verdicts.index(Verdict.STOP) + 1) * DT
    assert 0.300 <= hold_s <= 0.300 + 1.5 * DT and 1.000 <= stop_s <= 1.000 + 1.5 * DT
    # A hold clears by itself when the detector comes back; a stop does not.
    other = Ticker(SafetyMonitor(SafetyConfig()))
    other.monitor.zero_check(np.zeros(6), other.t)
    other.monitor.set_phase(Phase.SWEEP, other.t)
    for _ in range(400):
        other.tick(wrench=pressing(5.0))
    other.monitor.detector_output(other.t)
    assert other.tick(wrench=pressing(5.0)).verdict is Verdict.CONTINUE


def test_qp_failures_hold_then_stop_after_n_ticks(ticker: Ticker) -> None:
    monitor = ticker.monitor
    assert monitor.note_qp(False, ticker.t).verdict is Verdict.HOLD
    assert monitor.note_qp(True, ticker.t) is CONTINUE_DECISION
    verdicts = [monitor.note_qp(False, ticker.t).verdict for _ in range(10)]
    assert verdicts == [Verdict.HOLD] * 9 + [Verdict.STOP]
    assert monitor.stop_request is not None and monitor.stop_request.reason is Rule.QP_FAILURE


def test_events_are_logged_once_per_rise_in_severity(ticker: Ticker) -> None:
    for _ in range(5):
        ticker.tick(wrench=pressing(19.0))
    ticker.tick(wrench=pressing(5.0))
    ticker.tick(wrench=pressing(19.0))
    log = ticker.monitor.pop_events()
    assert [(e.rule, e.verdict) for e in log] == [(Rule.FORCE, Verdict.WARN)] * 2
    assert ticker.monitor.pop_events() == []


def test_a_disabled_rule_is_not_checked_but_blocks_a_scan() -> None:
    config = dataclasses.replace(SafetyConfig(), force=ForceLimits(enabled=False))
    t = Ticker(SafetyMonitor(config))
    assert t.tick(wrench=pressing(26.0)).verdict is Verdict.CONTINUE
    with pytest.raises(SafetyConfigError, match="disabled: force"):
        config.validate_for_scan()
