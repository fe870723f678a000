"""Property tests: whatever the controller asks, the filtered motion stays in the box and under the speed cap.

The plant is a 6-joint arm whose tip moves linearly in q (p = p0 + J (q - q0)), integrated the way the
position-streamed backends integrate (q̇⁺ = q̇ + q̈ dt, q⁺ = q + q̇⁺ dt). Its Jacobian, the references, the gains
and the extra command noise are drawn at random.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safety_helpers import P_START_M, Q_HOME

from controller.errors import SafetyConfigError
from controller.safety import Box, CommandFilter, FilterLimits, SafetyConfig

N = 6
DDQ_MAX = (4.0,) * N
DQ_MAX = (1.5,) * N
BOX = SafetyConfig().motion.workspace
RETREAT_CAP_M_S = SafetyConfig().motion.speed_far_m_s  # the filter does not brake a yield below the far cap
OUT_OF_THE_PATIENT = np.array([-1.0, 0.0, 0.0])  # the probe presses along world +x (safety_helpers)

PROPERTY = settings(max_examples=80, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def make_limits(speed_cap_m_s: float, margin_m: float = 0.002) -> FilterLimits:
    return FilterLimits.from_safety(
        SafetyConfig(),
        near_patient=speed_cap_m_s <= SafetyConfig().motion.speed_near_patient_m_s,
        ddq_max_rad_s2=DDQ_MAX,
        dq_max_rad_s=DQ_MAX,
        margin_m=margin_m,
    )


def simulate(
    seed: int,
    ticks: int,
    dt_s: float,
    speed_cap_m_s: float,
    kp: float,
    kd: float,
    noise: float,
    start: np.ndarray,
    retreat_axis: np.ndarray | None = None,
) -> None:
    """With ``retreat_axis`` (unit, away from the patient) the tip's velocity along it may exceed the cap, up to the
    retreat cap; the rest of it (across the axis, or towards the patient) keeps the cap."""
    rng = np.random.default_rng(seed)
    J = rng.normal(scale=0.3, size=(3, N))  # [m/rad]
    J_pinv = np.linalg.pinv(J)
    limits = make_limits(speed_cap_m_s)
    filt = CommandFilter(limits, dt_s)
    q0 = Q_HOME.copy()
    q, dq = q0.copy(), np.zeros(N)
    p0 = start.copy()
    # References inside, on and far outside the box, switched every 50 ticks.
    refs = rng.uniform(np.array(BOX.lo_m) - 0.5, np.array(BOX.hi_m) + 0.5, size=(ticks // 50 + 1, 3))
    a_max = np.array(DDQ_MAX)
    joint_lo = np.array([lo for lo, _ in limits.joint_limits_rad])
    joint_hi = np.array([hi for _, hi in limits.joint_limits_rad])
    for k in range(ticks):
        p = p0 + J @ (q - q0)
        v = J @ dq
        a_tip = kp * (refs[k // 50] - p) - kd * v
        ddq_cmd = J_pinv @ a_tip + noise * rng.standard_normal(N)
        out = filt.apply(q, dq, ddq_cmd, J, p, retreat_axis_world=retreat_axis)
        assert out.feasible, f"tick {k}: the filter found no safe command from a safe state"
        assert np.all(np.abs(out.ddq_rad_s2) <= a_max * (1 + 1e-9) + 1e-12), f"tick {k}: acceleration limit"
        dq = dq + out.ddq_rad_s2 * dt_s
        q = q + dq * dt_s
        p = p0 + J @ (q - q0)
        v = J @ dq
        if retreat_axis is not None:
            retreat = max(float(v @ retreat_axis), 0.0)
            assert retreat <= RETREAT_CAP_M_S * (1 + 1e-9), f"tick {k}: retreat {retreat} above {RETREAT_CAP_M_S}"
            v = v - retreat * retreat_axis
        speed = float(np.linalg.norm(v))
        assert speed <= speed_cap_m_s * (1 + 1e-9), f"tick {k}: tip speed {speed} above cap {speed_cap_m_s}"
        assert np.all(p >= np.array(BOX.lo_m) - 1e-12) and np.all(p <= np.array(BOX.hi_m) + 1e-12), (
            f"tick {k}: tip {p} left the box {BOX}"
        )
        assert np.all(q >= joint_lo - 1e-12) and np.all(q <= joint_hi + 1e-12), f"tick {k}: joint range"


@PROPERTY
@given(
    seed=st.integers(0, 2**32 - 1),
    kp=st.floats(0.0, 5e4),
    kd=st.floats(0.0, 500.0),
    noise=st.sampled_from([0.0, 1.0, 100.0, 1e4]),
    dt_s=st.sampled_from([1e-3, 5e-3]),
)
def test_commanded_motion_near_the_patient_keeps_box_and_cap(
    seed: int, kp: float, kd: float, noise: float, dt_s: float
) -> None:
    # Start at the sweep's start point, 2 mm from the box face that limits pressing.
    start = P_START_M.copy()
    simulate(seed, 400, dt_s, 0.010, kp, kd, noise, start)


@PROPERTY
@given(
    seed=st.integers(0, 2**32 - 1),
    kp=st.floats(0.0, 5e4),
    kd=st.floats(0.0, 500.0),
    noise=st.sampled_from([0.0, 10.0, 1e4]),
    corner=st.integers(0, 7),
)
def test_fast_commanded_motion_keeps_box_and_far_cap_from_any_corner(
    seed: int, kp: float, kd: float, noise: float, corner: int
) -> None:
    lo, hi = np.array(BOX.lo_m) + 0.01, np.array(BOX.hi_m) - 0.01
    start = np.where([(corner >> i) & 1 for i in range(3)], hi, lo)
    simulate(seed, 400, 1e-3, 0.25, kp, kd, noise, start)


@PROPERTY
@given(
    seed=st.integers(0, 2**32 - 1),
    kp=st.floats(0.0, 5e4),
    kd=st.floats(0.0, 500.0),
    noise=st.sampled_from([0.0, 1.0, 100.0, 1e4]),
)
def test_a_yield_along_the_probe_axis_is_not_braked_but_across_it_the_cap_holds(
    seed: int, kp: float, kd: float, noise: float
) -> None:
    # Pushed back by the skin: away from the patient along the axis up to the retreat cap, the near cap otherwise.
    simulate(seed, 400, 1e-3, 0.010, kp, kd, noise, P_START_M.copy(), retreat_axis=OUT_OF_THE_PATIENT)


def test_a_retreat_at_the_patients_speed_passes_only_along_the_given_axis() -> None:
    J = np.eye(3, N) * 0.3
    filt = CommandFilter(make_limits(0.010), 1e-3)
    dq = np.zeros(N)
    dq[0] = -0.035 / 0.3  # the tip moving out of the patient (−x) at 35 mm/s, the sudden movement
    hold = np.zeros(N)
    out = filt.apply(Q_HOME, dq, hold, J, P_START_M, retreat_axis_world=OUT_OF_THE_PATIENT)
    assert not out.limited and out.scale == 1.0
    braked = filt.apply(Q_HOME, dq, hold, J, P_START_M)  # not pushed back: the near cap brakes it
    assert braked.limited and float(np.linalg.norm(J @ (dq + braked.ddq_rad_s2 * 1e-3))) < 0.035
    sideways = np.zeros(N)
    sideways[2] = 0.035 / 0.3  # the same speed across the axis is braked, axis or not
    across = filt.apply(Q_HOME, sideways, hold, J, P_START_M, retreat_axis_world=OUT_OF_THE_PATIENT)
    assert across.limited


def test_a_command_far_from_every_limit_passes_unchanged() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(scale=0.3, size=(3, N))
    filt = CommandFilter(make_limits(0.25), 1e-3)
    ddq = 0.1 * rng.standard_normal(N)
    out = filt.apply(Q_HOME, np.zeros(N), ddq, J, np.array([0.45, 0.0, 0.6]))
    assert out.scale == 1.0 and not out.limited and out.feasible
    np.testing.assert_array_equal(out.ddq_rad_s2, ddq)


def test_a_nan_command_brakes() -> None:
    J = np.eye(3, N) * 0.3
    filt = CommandFilter(make_limits(0.25), 1e-3)
    dq = np.full(N, 0.01)
    out = filt.apply(Q_HOME, dq, np.full(N, np.nan), J, np.array([0.45, 0.0, 0.6]))
    assert out.limited and np.all(np.isfinite(out.ddq_rad_s2))
    assert np.all(np.abs(dq + out.ddq_rad_s2 * 1e-3) < np.abs(dq))


def test_outside_the_box_the_filter_reports_infeasible_and_brakes() -> None:
    J = np.eye(3, N) * 0.3
    filt = CommandFilter(make_limits(0.25), 1e-3)
    dq = np.zeros(N)
    dq[0] = 0.1  # tip moving +x at 30 mm/s, already past the box's x face
    out = filt.apply(Q_HOME, dq, np.zeros(N), J, np.array([0.70, 0.0, 0.6]))
    assert not out.feasible and out.scale == 0.0


def test_limits_need_one_entry_per_joint() -> None:
    with pytest.raises(SafetyConfigError, match="one entry per joint"):
        FilterLimits(
            workspace=Box((0, 0, 0), (1, 1, 1)),
            speed_cap_m_s=0.01,
            ddq_max_rad_s2=(1.0,) * 6,
            dq_max_rad_s=(1.0,) * 5,
            joint_limits_rad=((-1.0, 1.0),) * 6,
        )
