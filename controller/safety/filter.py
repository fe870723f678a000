"""Filter on the commanded joint accelerations: the commanded probe motion stays in the workspace box, under
the speed cap, inside the joint range, within the joint acceleration limits.

Dependency-free (NumPy, and numba to compile the per-tick arithmetic): the worker passes q, q̇, the QP's q̈
and the probe's linear Jacobian as arrays, so any dynamics model can feed it.

How it works. The command is integrated as the position-streamed backends do (semi-implicit Euler):
q̇⁺ = q̇ + q̈ dt, q⁺ = q + q̇⁺ dt, and the tip moves by J q̇⁺ dt. Two candidate next velocities are formed,

* the command, q̇⁺_c, with q̈ clipped to ±q̈_max (and q̇⁺ to ±q̇_max),
* the brake, q̇⁺_b = β q̇ with β = max(0, 1 - dt / T), T = max_j |q̇_j| / q̈_max,j: every joint slows in
  proportion, as fast as the slowest-to-stop joint allows, so the tip keeps its direction and slows linearly,

and the filter sends q̇⁺(s) = q̇⁺_b + s (q̇⁺_c - q̇⁺_b) with the largest s in [0, 1] it can show safe. Both ends
respect the acceleration limits, so every s does. "Safe" means: the tip speed |J q̇⁺| is under the cap (while
the skin pushes the probe back, its velocity along the probe axis away from the patient is a compliant retreat,
held to its own cap, and only the rest counts against the speed cap: see ``CommandFilter.apply``), and the
point where braking from q̇⁺ would end, x + y (dt + T⁺/2) with y the next velocity, lies inside the box, for the
tip (x = p) and for each joint (x = q, box = joint range). From a safe state the brake (s = 0) is safe again, so
once safe the commanded motion stays safe for good.

The guarantee is exact when the tip moves linearly in q (J constant over a tick and over the braking
distance); for a real arm the error is second order in the step (|q̇|² dt² times the curvature of the
kinematics), which is why the workspace box keeps a margin (``FilterLimits.margin_m``).

For torque-controlled backends the worker must correct the torques to the filtered accelerations, e.g.
τ_f = τ + M (q̈_f - q̈), when ``limited`` is true.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from controller.errors import SafetyConfigError
from controller.safety.config import Box, SafetyConfig

FloatArray = npt.NDArray[np.float64]

_BISECTION_STEPS = 14  # s resolution 6e-5


@numba.njit(cache=True)
def _largest_root_below_one(v0: FloatArray, v1: FloatArray, cap2: float) -> float:
    """Largest s in [0, 1] with |v0 + s v1|² <= cap2, given s = 0 satisfies it (1.0 when all of [0, 1] does)."""
    a = b = c = 0.0
    for i in range(v0.shape[0]):
        a += v1[i] * v1[i]
        b += v0[i] * v1[i]
        c += v0[i] * v0[i]
    c -= cap2
    if a <= 0.0 or a + 2 * b + c <= 0.0:
        return 1.0
    disc = max(b * b - a * c, 0.0)
    root = (-b + disc**0.5) / a
    return min(1.0, max(0.0, root * (1 - 1e-9)))


@numba.njit(cache=True)
def _safe(
    s: float,
    x: FloatArray,
    y0: FloatArray,
    y1: FloatArray,
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    dt: float,
    cap2: float,
    n_tip: int,
    axis: FloatArray,
    retreat_cap2: float,
) -> bool:
    """The tip speed at scale s is under the cap and braking from there ends inside the box and joint range.
    A nonzero ``axis`` (unit, away from the patient) takes a retreat along it out of the cap, under its own."""
    speed2 = 0.0
    along = 0.0
    for i in range(n_tip):
        yi = y0[i] + s * y1[i]
        speed2 += yi * yi
        along += yi * axis[i]
    if along > 0.0:
        if along * along > retreat_cap2:
            return False
        speed2 -= along * along
    if speed2 > cap2:
        return False
    t_stop = 0.0
    for j in range(n_tip, x.shape[0]):
        t_stop = max(t_stop, abs(y0[j] + s * y1[j]) / a[j - n_tip])
    horizon = dt + 0.5 * t_stop
    for i in range(x.shape[0]):
        yi = y0[i] + s * y1[i]
        end = x[i] + yi * horizon
        if (yi > 0 and end > hi[i]) or (yi < 0 and end < lo[i]):
            return False
    return True


@numba.njit(cache=True)
def _filter_kernel(
    q: FloatArray,
    dq: FloatArray,
    ddq_in: FloatArray,
    J: FloatArray,
    p: FloatArray,
    a: FloatArray,
    v_max: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    dt: float,
    cap2: float,
    axis: FloatArray,
    retreat_cap2: float,
    bisection_steps: int,
    ddq_out: FloatArray,
) -> tuple[float, bool, bool]:
    """See the module docstring: brake and command candidates, then the largest safe scale s between them."""
    n, n_tip = dq.shape[0], 3
    command_finite = True
    for j in range(n):
        if not np.isfinite(ddq_in[j]):
            command_finite = False
    t_now = 0.0
    for j in range(n):
        t_now = max(t_now, abs(dq[j]) / a[j])
    beta = max(0.0, 1.0 - dt / t_now) if t_now > 0 else 0.0
    dq_brake = beta * dq
    dq_cmd = np.empty(n)
    for j in range(n):
        if command_finite:
            a_dt = a[j] * dt
            v = dq[j] + min(max(ddq_in[j] * dt, -a_dt), a_dt)
            v = min(max(v, -v_max[j]), v_max[j])
            dq_cmd[j] = min(max(v, dq[j] - a_dt), dq[j] + a_dt)
        else:
            dq_cmd[j] = dq_brake[j]  # a NaN command brakes
    m = n_tip + n
    x, y0, y1 = np.empty(m), np.empty(m), np.empty(m)
    delta = dq_cmd - dq_brake
    for i in range(n_tip):
        x[i] = p[i]
        s0 = 0.0
        s1 = 0.0
        for j in range(n):
            s0 += J[i, j] * dq_brake[j]
            s1 += J[i, j] * delta[j]
        y0[i], y1[i] = s0, s1
    for j in range(n):
        x[n_tip + j], y0[n_tip + j], y1[n_tip + j] = q[j], dq_brake[j], delta[j]
    if _safe(1.0, x, y0, y1, a, lo, hi, dt, cap2, n_tip, axis, retreat_cap2):
        s, feasible = 1.0, True
    elif not _safe(0.0, x, y0, y1, a, lo, hi, dt, cap2, n_tip, axis, retreat_cap2):
        s, feasible = 0.0, False
    else:
        lo_s, hi_s = 0.0, 1.0
        # The speed cap alone is a quadratic in s; when it is the binding limit its root is the answer. With a
        # retreat axis the speed limits are piecewise (still convex in s): the bisection finds the largest safe s.
        exempt = axis[0] != 0.0 or axis[1] != 0.0 or axis[2] != 0.0
        s_speed = 1.0 if exempt else _largest_root_below_one(y0[:n_tip], y1[:n_tip], cap2)
        if s_speed < 1.0:
            if _safe(s_speed, x, y0, y1, a, lo, hi, dt, cap2, n_tip, axis, retreat_cap2):
                lo_s = hi_s = s_speed
            else:
                hi_s = s_speed
        if hi_s > lo_s:
            for _ in range(bisection_steps):
                mid = 0.5 * (lo_s + hi_s)
                if _safe(mid, x, y0, y1, a, lo, hi, dt, cap2, n_tip, axis, retreat_cap2):
                    lo_s = mid
                else:
                    hi_s = mid
        s, feasible = lo_s, True
    limited = s < 1.0 or not command_finite
    for j in range(n):
        ddq_out[j] = (dq_brake[j] + s * delta[j] - dq[j]) / dt
        if abs(ddq_out[j] - ddq_in[j]) > 1e-12:
            limited = True
    return s, feasible, limited


@dataclass(frozen=True)
class FilterLimits:
    """What the filter enforces. Per-joint values are (n,) tuples [rad, rad/s, rad/s²]."""

    workspace: Box
    speed_cap_m_s: float
    ddq_max_rad_s2: tuple[float, ...]
    dq_max_rad_s: tuple[float, ...]
    joint_limits_rad: tuple[tuple[float, float], ...]
    margin_m: float = 0.002  # shrinks the box: room for the kinematics' curvature within a tick
    # The cap on a retreat along the probe axis away from the patient while the skin pushes the probe back
    # (``CommandFilter.apply(retreat_axis_world=...)``). None: the speed cap.
    retreat_speed_cap_m_s: float | None = None

    def __post_init__(self) -> None:
        n = len(self.ddq_max_rad_s2)
        if len(self.dq_max_rad_s) != n or len(self.joint_limits_rad) != n:
            raise SafetyConfigError(
                f"FilterLimits: ddq_max_rad_s2 ({n}), dq_max_rad_s ({len(self.dq_max_rad_s)}) and joint_limits_rad "
                f"({len(self.joint_limits_rad)}) must have one entry per joint"
            )
        if not all(a > 0 for a in self.ddq_max_rad_s2) or not all(v > 0 for v in self.dq_max_rad_s):
            raise SafetyConfigError("FilterLimits: joint speed and acceleration limits must be > 0")
        if not self.speed_cap_m_s > 0:
            raise SafetyConfigError(f"FilterLimits.speed_cap_m_s={self.speed_cap_m_s} must be > 0")
        lo, hi = self.workspace.lo_m, self.workspace.hi_m
        if any(h - lo_ <= 2 * self.margin_m for lo_, h in zip(lo, hi, strict=True)):
            raise SafetyConfigError(f"FilterLimits.margin_m={self.margin_m} leaves no room in the box {self.workspace}")

    @classmethod
    def from_safety(
        cls,
        config: SafetyConfig,
        *,
        near_patient: bool,
        ddq_max_rad_s2: tuple[float, ...],
        dq_max_rad_s: tuple[float, ...],
        margin_m: float = 0.002,
    ) -> FilterLimits:
        """The monitor's workspace, speed cap and joint range (with its margin) for the filter."""
        m = config.motion
        margin = m.joint_margin_rad
        return cls(
            workspace=m.workspace,
            speed_cap_m_s=m.speed_near_patient_m_s if near_patient else m.speed_far_m_s,
            ddq_max_rad_s2=ddq_max_rad_s2,
            dq_max_rad_s=dq_max_rad_s,
            joint_limits_rad=tuple((lo + margin, hi - margin) for lo, hi in m.joint_limits_rad),
            margin_m=margin_m,
            # A yield is not braked below the far cap: braking it would press the probe into whatever pushes it
            # back, the force spike yielding avoids. The monitor's own retreat cap (MotionLimits.speed_retreat_m_s)
            # stops a retreat faster than a patient moves (a push carrying the probe away).
            retreat_speed_cap_m_s=m.speed_far_m_s,
        )


@dataclass(frozen=True)
class FilteredCommand:
    ddq_rad_s2: FloatArray  # (n,) the accelerations to send
    scale: float  # s: 1 = the command unchanged (apart from clipping), 0 = full brake
    limited: bool  # the command was changed (clipped or scaled)
    feasible: bool  # False when even the brake cannot keep the limits (the state was already outside them)


class CommandFilter:
    """Scales the commanded joint accelerations so the commanded motion keeps ``FilterLimits``."""

    def __init__(self, limits: FilterLimits, dt_s: float) -> None:
        if not dt_s > 0:
            raise SafetyConfigError(f"CommandFilter dt_s={dt_s} must be > 0")
        self.limits, self.dt_s = limits, dt_s
        self._a = np.asarray(limits.ddq_max_rad_s2, dtype=float)
        self._v = np.asarray(limits.dq_max_rad_s, dtype=float)
        m = limits.margin_m
        box_lo = np.asarray(limits.workspace.lo_m) + m
        box_hi = np.asarray(limits.workspace.hi_m) - m
        joints = np.asarray(limits.joint_limits_rad, dtype=float)
        self._lo = np.concatenate([box_lo, joints[:, 0]])
        self._hi = np.concatenate([box_hi, joints[:, 1]])
        self._cap2 = (limits.speed_cap_m_s * (1 + 1e-12)) ** 2
        retreat = limits.retreat_speed_cap_m_s
        self._retreat_cap_m_s = limits.speed_cap_m_s if retreat is None else retreat
        self._no_axis = np.zeros(3)
        size = 3 + len(joints)
        self._x, self._y0, self._y1 = np.zeros(size), np.zeros(size), np.zeros(size)

    def apply(
        self,
        q_rad: FloatArray,
        dq_rad_s: FloatArray,
        ddq_rad_s2: FloatArray,
        J_lin_world: FloatArray,
        p_world_probe_m: FloatArray,
        speed_cap_m_s: float | None = None,
        retreat_axis_world: FloatArray | None = None,
    ) -> FilteredCommand:
        """Filter one tick's command. ``J_lin_world`` is the (3, n) linear part of the probe-tip Jacobian [m/rad].

        ``retreat_axis_world`` (3,) unit, the probe's axis pointing away from the patient, given while the skin pushes
        the probe back: the tip's velocity along it (away) is capped by the retreat cap (at least the speed cap)
        instead, the rest of the velocity (across the axis, or towards the patient) by the speed cap.

        The arithmetic is a compiled kernel (``_filter_kernel``): it runs every control tick, and as ~30 numpy calls
        on 3–9 element arrays it cost ~40 µs; the kernel does the same in a few."""
        cap2 = self._cap2 if speed_cap_m_s is None else (speed_cap_m_s * (1 + 1e-12)) ** 2
        retreat_cap2 = max((self._retreat_cap_m_s * (1 + 1e-12)) ** 2, cap2)
        axis = self._no_axis if retreat_axis_world is None else np.asarray(retreat_axis_world, dtype=float)
        ddq_out = np.empty(len(self._a))
        s, feasible, limited = _filter_kernel(
            np.asarray(q_rad, dtype=float),
            np.asarray(dq_rad_s, dtype=float),
            np.asarray(ddq_rad_s2, dtype=float),
            np.ascontiguousarray(J_lin_world, dtype=float),
            np.asarray(p_world_probe_m, dtype=float),
            self._a,
            self._v,
            self._lo,
            self._hi,
            self.dt_s,
            cap2,
            axis,
            retreat_cap2,
            _BISECTION_STEPS,
            ddq_out,
        )
        return FilteredCommand(ddq_rad_s2=ddq_out, scale=s, limited=limited, feasible=feasible)
