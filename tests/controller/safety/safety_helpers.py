"""Observations for the safety tests: the probe at the Section IV-A start point pressing along world +x."""

from __future__ import annotations

import numpy as np

from controller.robots.base import Observation

# Probe z (into the patient) along world +x; probe y (sweep) along world y.
R_WORLD_PROBE = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
P_START_M = np.array([0.6, 0.0, 0.6])
Q_HOME = np.array([0.0, -0.5, -0.5, 0.0, 0.5, 0.0])


def make_obs(
    time_s: float,
    seq: int,
    *,
    wrench: tuple[float, ...] = (0.0,) * 6,
    p_m: np.ndarray | tuple[float, float, float] = tuple(P_START_M),
    q: np.ndarray = Q_HOME,
    R: np.ndarray = R_WORLD_PROBE,
) -> Observation:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p_m
    return Observation(
        time_s=time_s,
        q_rad=np.asarray(q, dtype=float),
        dq_rad_s=np.zeros(6),
        T_world_probe=T,
        wrench_world=np.asarray(wrench, dtype=float),
        wrench_seq=seq,
    )


def pressing(force_n: float) -> tuple[float, ...]:
    """The wrench of the surface pushing back on a probe that presses with ``force_n`` along world +x."""
    return (-force_n, 0.0, 0.0, 0.0, 0.0, 0.0)
