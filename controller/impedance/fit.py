"""Learning the gains (paper Section III): demonstrations -> aligned ξ -> GMM/EM -> GMR -> mapped gains.

Four quantities are modelled, each with its own GMM over (d, ξ) in 4 dimensions (d = time by default):

=================  ==============================  ========================  ======================
quantity           ξ                               its inverse covariance    becomes
=================  ==============================  ========================  ======================
position           p_u [m]                         [1/m²]                    K_u^P [N/m]
velocity           ṗ_u [m/s]                       [s²/m²]                   K_u^D [N·s/m]
orientation        ωθ [rad], eq. (18)              [1/rad²]                  K_R^P [N·m/rad]
angular_velocity   ω_E [rad/s]                     [s²/rad²]                 K_R^D [N·m·s/rad]
=================  ==============================  ========================  ======================

Orientation: ωθ is taken about a reference orientation, R = exp(S(ωθ)) R_ref, with R_ref the chordal mean of
all samples (default), or about the identity as in the paper (``orientation_reference="identity"``). A probe
pointing down is a half-turn from the identity (θ ≈ π), where the paper's coordinates sit next to the branch
cut; about the mean they stay small, and their covariance is in world axes like the gains. Either way each
demonstration's log is unwrapped onto one branch, starting near the same point for every demonstration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.impedance.alignment import AlignedDemonstrations, align
from controller.impedance.demonstration import DEMO_SAMPLE_RATE_HZ, Demonstration, validate_set
from controller.impedance.gains import EigenMap, GainRanges, gains_from_covariances, raw_inverse
from controller.impedance.gmm import Gmm, GmmConfig, GmmFit, fit_gmm
from controller.impedance.regression import GmrResult, regress
from controller.impedance.schedule import GainSchedule
from controller.impedance.so3 import log_sequence, mean_rotation

FloatArray = npt.NDArray[np.float64]

QUANTITIES: tuple[str, ...] = ("position", "velocity", "orientation", "angular_velocity")
UNITS: dict[str, str] = {"position": "m", "velocity": "m/s", "orientation": "rad", "angular_velocity": "rad/s"}
GAIN_OF: dict[str, str] = {
    "position": "K_u_P",
    "velocity": "K_u_D",
    "orientation": "K_R_P",
    "angular_velocity": "K_R_D",
}


@dataclass(frozen=True)
class FitConfig:
    gmm: GmmConfig = field(default_factory=GmmConfig)
    n_points: int = 200  # N of the paper: 10 s at 20 Hz
    use_dtw: bool = True
    ranges: GainRanges = field(default_factory=GainRanges)
    sample_rate_hz: float = DEMO_SAMPLE_RATE_HZ
    orientation_reference: Literal["mean", "identity"] = "mean"


@dataclass(frozen=True)
class QuantityModel:
    """One ξ: its aligned samples, GMM, EM statistics, GMR at the schedule times and the raw inverse."""

    name: str
    samples: FloatArray  # (M, N, 3) aligned ξ of every demonstration
    fit: GmmFit
    gmr: GmrResult  # at the schedule's time_s
    raw_inverse: FloatArray  # (N, 3, 3) cov(ξ(d))⁻¹ before mapping

    @property
    def gmm(self) -> Gmm:
        return self.fit.gmm


@dataclass(frozen=True)
class SourceDemo:
    demo_id: str
    digest: str
    duration_s: float
    n_samples: int
    source: str
    robot: str
    phantom: str
    seed: int | None


@dataclass(frozen=True)
class GainsModel:
    """Everything ``sonospine.gains/1`` stores: the schedule, how it was learned and from what."""

    time_s: FloatArray  # (N,) [s]
    quantities: dict[str, QuantityModel]
    schedule: GainSchedule
    maps: dict[str, EigenMap]
    R_world_ref: FloatArray  # (3, 3) orientation the ωθ are taken about
    sources: list[SourceDemo]
    config: FitConfig
    fit_time_s: float
    aligned: AlignedDemonstrations


def orientation_coordinates(
    R_world_probe: FloatArray, reference: Literal["mean", "identity"]
) -> tuple[FloatArray, FloatArray]:
    """(M, N, 3, 3) -> ωθ (M, N, 3) on one branch per demonstration, and the reference R_ref (3, 3)."""
    R_ref = mean_rotation(R_world_probe) if reference == "mean" else np.eye(3)
    relative = R_world_probe @ R_ref.T
    first = log_sequence(relative[0])
    coords = [first] + [log_sequence(r, start_near=first[0]) for r in relative[1:]]
    return np.stack(coords), R_ref


def arc_length_progress(mean_position_m: FloatArray) -> FloatArray:
    """(N, 3) -> (N,) ∈ [0, 1]: fraction of the mean path's length covered (the "progress along the spine")."""
    steps = np.linalg.norm(np.diff(mean_position_m, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    return s / s[-1] if s[-1] > 0.0 else np.linspace(0.0, 1.0, len(s))


def fit_quantity(name: str, time_s: FloatArray, samples: FloatArray, config: GmmConfig) -> QuantityModel:
    """GMM over (d, ξ) of the stacked demonstrations, then GMR at ``time_s``."""
    M, N, _ = samples.shape
    X = np.column_stack([np.tile(time_s, M), samples.reshape(M * N, -1)])
    fit = fit_gmm(X, config)
    result = regress(fit.gmm, time_s)
    return QuantityModel(name=name, samples=samples, fit=fit, gmr=result, raw_inverse=raw_inverse(result.covariance))


def fit_gains(demos: list[Demonstration], config: FitConfig | None = None) -> GainsModel:
    """Learn a ``GainSchedule`` from demonstrations; raises ``DemonstrationError`` on unusable input."""
    config = config or FitConfig()
    validate_set(demos, config.gmm.n_components, config.n_points, config.sample_rate_hz)
    start = time.perf_counter()
    aligned = align(demos, n_points=config.n_points, use_dtw=config.use_dtw)
    orientation, R_ref = orientation_coordinates(aligned.R_world_probe, config.orientation_reference)
    samples = {
        "position": aligned.position_m,
        "velocity": aligned.velocity_m_s,
        "orientation": orientation,
        "angular_velocity": aligned.angular_velocity_rad_s,
    }
    quantities = {name: fit_quantity(name, aligned.time_s, samples[name], config.gmm) for name in QUANTITIES}
    profile = gains_from_covariances(
        quantities["position"].gmr.covariance,
        quantities["velocity"].gmr.covariance,
        quantities["orientation"].gmr.covariance,
        quantities["angular_velocity"].gmr.covariance,
        ranges=config.ranges,
    )
    progress = arc_length_progress(quantities["position"].gmr.mean)
    schedule = GainSchedule(aligned.time_s, profile.table, progress=progress, ranges=config.ranges)
    fit_time_s = time.perf_counter() - start
    sources = [
        SourceDemo(
            demo_id=d.demo_id,
            digest=d.digest(),
            duration_s=d.duration_s,
            n_samples=d.n_samples,
            source=d.provenance.source,
            robot=d.provenance.robot,
            phantom=d.provenance.phantom,
            seed=d.provenance.seed,
        )
        for d in demos
    ]
    return GainsModel(
        time_s=aligned.time_s,
        quantities=quantities,
        schedule=schedule,
        maps=profile.maps,
        R_world_ref=R_ref,
        sources=sources,
        config=config,
        fit_time_s=fit_time_s,
        aligned=aligned,
    )
