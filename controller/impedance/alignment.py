"""Bring M demonstrations onto one time axis of N points: DTW to a reference, then uniform resampling.

The reference is the demonstration of median duration. Each demonstration is aligned to it by DTW on the
probe-tip position (metres, unscaled, so lateral wobble weighs what it measures and progress along the sweep
dominates). For every reference sample the matched samples' mean time gives a monotone map τ_m(t_ref); the
demonstration is then read at τ_m(t_n) on N uniform reference times t_n: positions, velocities and wrench by
linear interpolation, orientations by slerp. With ``use_dtw=False`` every demonstration is instead stretched
linearly onto the reference's duration (the paper's "simply scale it").

Velocities are the recorded physical velocities at the matched instants, not re-scaled by the warp: the gains
regulate the probe's real motion, whatever pace a demonstrator happened to have.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from controller.impedance.demonstration import Demonstration
from controller.impedance.dtw import dtw

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class AlignedDemonstrations:
    """M demonstrations on the shared time axis ``time_s`` (N,) [s] of the reference demonstration."""

    time_s: FloatArray  # (N,)
    position_m: FloatArray  # (M, N, 3)
    R_world_probe: FloatArray  # (M, N, 3, 3)
    velocity_m_s: FloatArray  # (M, N, 3)
    angular_velocity_rad_s: FloatArray  # (M, N, 3)
    wrench_world: FloatArray  # (M, N, 6)
    reference_index: int
    dtw_cost: FloatArray  # (M,) alignment cost per demonstration (0 for the reference)
    demo_time_s: FloatArray  # (M, N) the instant of each demonstration read at each shared time

    @property
    def n_demos(self) -> int:
        return int(self.position_m.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.time_s.shape[0])


def _read_at(demo: Demonstration, t_s: FloatArray) -> tuple[FloatArray, ...]:
    t = np.clip(t_s, demo.time_s[0], demo.time_s[-1])

    def lerp(values: FloatArray) -> FloatArray:
        return np.column_stack([np.interp(t, demo.time_s, column) for column in values.T])

    R = Slerp(demo.time_s, Rotation.from_matrix(demo.R_world_probe))(t).as_matrix()
    return (
        lerp(demo.p_world_probe_m),
        R,
        lerp(demo.v_world_probe_m_s),
        lerp(demo.w_world_probe_rad_s),
        lerp(demo.wrench_world),
    )


def align(demos: list[Demonstration], n_points: int = 200, use_dtw: bool = True) -> AlignedDemonstrations:
    """Align ``demos`` to the median-duration one and resample all to ``n_points`` shared times."""
    durations = np.array([d.duration_s for d in demos])
    ref = int(np.argsort(durations)[len(durations) // 2])
    reference = demos[ref]
    t_ref = reference.time_s - reference.time_s[0]
    t_shared = np.linspace(0.0, t_ref[-1], n_points)
    fields: list[list[FloatArray]] = [[], [], [], [], []]
    costs, instants = [], []
    for m, demo in enumerate(demos):
        if m == ref or not use_dtw:
            tau_ref = demo.time_s[0] + t_ref * (demo.duration_s / reference.duration_s)
            costs.append(0.0)
        else:
            path = dtw(reference.p_world_probe_m, demo.p_world_probe_m, standardise=False)
            tau_ref = path.query_time_at_reference(demo.time_s, len(t_ref))
            costs.append(path.cost)
        tau = np.interp(t_shared, t_ref, tau_ref)
        instants.append(tau)
        for store, values in zip(fields, _read_at(demo, tau), strict=True):
            store.append(values)
    p, R, v, w, f = (np.stack(store) for store in fields)
    return AlignedDemonstrations(
        time_s=t_shared,
        position_m=p,
        R_world_probe=R,
        velocity_m_s=v,
        angular_velocity_rad_s=w,
        wrench_world=f,
        reference_index=ref,
        dtw_cost=np.array(costs),
        demo_time_s=np.stack(instants),
    )
