"""``GainSchedule``: the learned gains indexed by time (or by progress along the spine), looked up every tick.

The table holds the gains at the fitted sample times; between samples they are interpolated linearly (a convex
combination of symmetric positive-definite matrices stays so), outside the span they are held at the end
values. Building a schedule checks the damping ratio at every sample and every midpoint, so a table that would
under-damp the loop between samples is refused rather than discovered on a patient.

The per-tick path (``write_into`` / ``write_progress_into``) touches only preallocated memory: a bisection over
a Python list of sample times, then ``np.multiply`` / ``np.add`` into the caller's ``GainBuffer`` with
precomputed rows and row differences. ``sonospine bench gains`` measures it.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np
import numpy.typing as npt

from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.gains import GainRanges, ImpedanceGains, closed_loop_damping_ratio

FloatArray = npt.NDArray[np.float64]

_RANGE_TOLERANCE = 1e-9  # relative slack when checking gains against their ranges (float rounding)


class GainBuffer:
    """Preallocated output of a lookup: ``data`` (4, 3, 3) and its four (3, 3) views, reused every tick."""

    __slots__ = ("K_R_D", "K_R_P", "K_u_D", "K_u_P", "data")

    def __init__(self) -> None:
        self.data: FloatArray = np.zeros((4, 3, 3))
        self.K_u_P: FloatArray = self.data[0]  # [N/m]
        self.K_u_D: FloatArray = self.data[1]  # [N·s/m]
        self.K_R_P: FloatArray = self.data[2]  # [N·m/rad]
        self.K_R_D: FloatArray = self.data[3]  # [N·m·s/rad]

    def freeze(self) -> ImpedanceGains:
        """A copy as an immutable ``ImpedanceGains`` (allocates; not for the hot loop)."""
        return ImpedanceGains.from_stacked(self.data)


def _check_table(time_s: FloatArray, table: FloatArray, progress: FloatArray | None) -> None:
    if time_s.ndim != 1 or len(time_s) < 2:
        raise ImpedanceConfigError(f"schedule time_s must be (T,) with T ≥ 2; got shape {time_s.shape}")
    if table.shape != (len(time_s), 4, 3, 3):
        raise ImpedanceConfigError(f"schedule table must be ({len(time_s)}, 4, 3, 3); got {table.shape}")
    if not np.all(np.isfinite(table)) or not np.all(np.isfinite(time_s)):
        raise ImpedanceConfigError("schedule contains NaN or infinite values")
    if np.any(np.diff(time_s) <= 0.0):
        raise ImpedanceConfigError("schedule time_s must be strictly increasing")
    if progress is not None:
        if progress.shape != time_s.shape or np.any(np.diff(progress) < 0.0):
            raise ImpedanceConfigError("schedule progress must be (T,) and non-decreasing")
        if abs(progress[0]) > 1e-9 or abs(progress[-1] - 1.0) > 1e-9:
            raise ImpedanceConfigError(f"schedule progress must run from 0 to 1; got {progress[0]}..{progress[-1]}")


def _check_ranges(table: FloatArray, ranges: GainRanges) -> None:
    names = ("K_u_P", "K_u_D", "K_R_P", "K_R_D")
    m, inertia = ranges.apparent_mass_kg, ranges.apparent_inertia_kg_m2
    limits = (
        ranges.stiffness_n_per_m,
        ranges.damping_range(ranges.stiffness_n_per_m, m),
        ranges.rot_stiffness_nm_per_rad,
        ranges.damping_range(ranges.rot_stiffness_nm_per_rad, inertia),
    )
    for g, (name, (low, high)) in enumerate(zip(names, limits, strict=True)):
        eig = np.linalg.eigvalsh(table[:, g])
        if eig.min() < low * (1 - _RANGE_TOLERANCE) or eig.max() > high * (1 + _RANGE_TOLERANCE):
            raise ImpedanceConfigError(
                f"{name} eigenvalues span {eig.min():.6g}..{eig.max():.6g}; allowed: {low:.6g}..{high:.6g}"
            )


def _check_damping(table: FloatArray, ranges: GainRanges) -> float:
    mid = 0.5 * (table[1:] + table[:-1])
    worst = np.inf
    for label, kp, kd, mass in (
        ("translation", 0, 1, ranges.apparent_mass_kg),
        ("rotation", 2, 3, ranges.apparent_inertia_kg_m2),
    ):
        zeta = closed_loop_damping_ratio(
            np.concatenate([table[:, kp], mid[:, kp]]), np.concatenate([table[:, kd], mid[:, kd]]), mass
        )
        if zeta.min() < ranges.damping_ratio[0] - 1e-9:
            raise ImpedanceConfigError(
                f"{label} damping ratio falls to {zeta.min():.4f}; the damping rule needs ≥ {ranges.damping_ratio[0]}"
            )
        worst = min(worst, float(zeta.min()))
    return worst


class GainSchedule:
    """Physical gains (``ImpedanceGains``) as a function of time [s] or of progress along the spine [0, 1]."""

    def __init__(
        self,
        time_s: FloatArray,
        table: FloatArray,
        progress: FloatArray | None = None,
        ranges: GainRanges | None = None,
    ) -> None:
        """``time_s`` (T,) [s]; ``table`` (T, 4, 3, 3): K_u_P, K_u_D, K_R_P, K_R_D; ``progress`` (T,) ∈ [0, 1]."""
        time_s = np.array(time_s, dtype=np.float64)
        table = np.array(table, dtype=np.float64)
        progress = None if progress is None else np.array(progress, dtype=np.float64)
        _check_table(time_s, table, progress)
        self.ranges = ranges or GainRanges()
        _check_ranges(table, self.ranges)
        self.min_damping_ratio = _check_damping(table, self.ranges)
        self.time_s = time_s
        self.table = table
        self.progress = progress
        self._times = [float(t) for t in time_s]
        self._progress = None if progress is None else [float(p) for p in progress]
        delta = np.diff(table, axis=0)
        self._rows = [table[i] for i in range(len(table))]
        self._deltas = [delta[i] for i in range(len(delta))] + [np.zeros((4, 3, 3))]

    @property
    def duration_s(self) -> float:
        return self._times[-1] - self._times[0]

    def stretched(self, factor: float) -> GainSchedule:
        """The same profile taking ``factor`` times as long (a scan ``factor`` times slower than the demos)."""
        if not factor > 0.0:
            raise ImpedanceConfigError(f"stretch factor={factor}; it must be > 0")
        t0 = self.time_s[0]
        return GainSchedule(t0 + factor * (self.time_s - t0), self.table, self.progress, self.ranges)

    def for_duration(self, duration_s: float) -> GainSchedule:
        """Stretched so the profile lasts ``duration_s`` [s] (e.g. sweep length / scan speed)."""
        return self.stretched(duration_s / self.duration_s)

    def for_speed(self, demo_speed_m_s: float, scan_speed_m_s: float) -> GainSchedule:
        """Stretched for a scan at ``scan_speed_m_s`` of a profile demonstrated at ``demo_speed_m_s``."""
        if not (demo_speed_m_s > 0.0 and scan_speed_m_s > 0.0):
            raise ImpedanceConfigError(f"speeds must be > 0; got demo={demo_speed_m_s}, scan={scan_speed_m_s}")
        return self.stretched(demo_speed_m_s / scan_speed_m_s)

    @staticmethod
    def buffer() -> GainBuffer:
        return GainBuffer()

    def _write(self, keys: list[float], x: float, out: GainBuffer) -> None:
        i = bisect_right(keys, x) - 1
        if i < 0:
            i, w = 0, 0.0
        elif i >= len(keys) - 1:
            i, w = len(keys) - 1, 0.0
        else:
            span = keys[i + 1] - keys[i]
            w = (x - keys[i]) / span if span > 0.0 else 0.0
        np.multiply(self._deltas[i], w, out=out.data)
        np.add(out.data, self._rows[i], out=out.data)

    def write_into(self, t_s: float, out: GainBuffer) -> None:
        """Hot-loop lookup at time ``t_s`` [s] into ``out`` (no array allocation)."""
        self._write(self._times, t_s, out)

    def write_progress_into(self, progress: float, out: GainBuffer) -> None:
        """Hot-loop lookup at ``progress`` ∈ [0, 1] along the spine into ``out``."""
        if self._progress is None:
            raise ImpedanceConfigError("this schedule has no progress axis; index it by time")
        self._write(self._progress, progress, out)

    def at(self, t_s: float) -> ImpedanceGains:
        """Gains at time ``t_s`` [s] (allocates a result; use ``write_into`` in the control tick)."""
        out = GainBuffer()
        self.write_into(t_s, out)
        return out.freeze()

    def at_progress(self, progress: float) -> ImpedanceGains:
        """Gains at ``progress`` ∈ [0, 1] along the spine (allocates a result)."""
        out = GainBuffer()
        self.write_progress_into(progress, out)
        return out.freeze()
