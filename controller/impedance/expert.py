"""A simulated medical expert: M kinesthetic demonstrations of a scan along a back, with human variability.

What varies between demonstrations, and how (all seeded, so a seed reproduces the set bit for bit):

- **timing**: each demonstration lasts T_m = T · exp(N(0, ``duration_jitter``)) and progresses along the spine
  at an uneven pace u(τ) = τ + a₁ sin(2πτ)/(2π) + a₂ sin(4πτ)/(4π), |a₁| + |a₂| ≤ ``pace_jitter`` < 1, so it
  speeds up and slows down differently each time (the DTW step has something real to align);
- **path**: the probe follows the spinous-process line with a lateral deviation σ_x(y) · g_m(y), and tilts by
  σ_θ(y) · h_m(y) about world axes; g_m and h_m are smooth random functions with unit variance at every y
  (random Fourier series over the back's length), so σ(y) is exactly the demonstrations' spread;
- **where it varies**: σ(y) = σ_tight + (σ_loose − σ_tight) · bony_weight(y): demonstrations are tight where
  soft tissue is thick (lumbar) and dispersed over bony regions (thoracic), as the paper describes;
- **force**: the pressing force wanders around ``force_n`` by ``force_jitter_n``; the probe sinks into the
  tissue by force / tissue stiffness (soft where tissue is thick).

``guide(m, t)`` is the pose the expert's hand holds at time t (on the skin) and how hard it presses: teach mode
uses it as the guiding input of the arm. ``demonstration(m)`` samples the same hand at 20 Hz directly, with the
probe sunk into the tissue by force / stiffness (a kinematic demonstration, no robot in the loop).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np
import numpy.typing as npt

from controller.impedance.back import BackSurface, ParametricBack
from controller.impedance.demonstration import DEMO_SAMPLE_RATE_HZ, Demonstration, FrameNames, Provenance
from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.so3 import exp_map, log_map

FloatArray = npt.NDArray[np.float64]

_DIFF_STEP_S = 1e-4  # central differences of the analytic pose for the recorded velocities


def default_T_world_patient(length_m: float = 0.40) -> FloatArray:
    """Prone patient in front of the arm: P's z (posterior) is world up, y (cranial) along world y.

    Then x (patient right) = y × z is world x. The back's length is centred on world y = 0 at x = 0.40 m,
    with P's origin (the skin at the caudal end) 0.15 m above the base: inside the xArm 6's reach with the
    probe pointing down.
    """
    T = np.eye(4)
    T[:3, 3] = (0.40, -0.5 * length_m, 0.15)
    return T


@dataclass(frozen=True)
class ExpertConfig:
    duration_s: float = 10.0  # the paper's 10 s demonstrations
    duration_jitter: float = 0.08  # log-normal σ of the demonstration length
    pace_jitter: float = 0.35
    lateral_sigma_m: tuple[float, float] = (0.0008, 0.006)  # σ_x: tight (soft tissue), loose (bony)
    tilt_sigma_rad: tuple[float, float] = (np.deg2rad(0.6), np.deg2rad(4.0))
    force_n: float = 10.0
    force_jitter_n: float = 1.0
    tissue_stiffness_n_per_m: tuple[float, float] = (1500.0, 8000.0)  # thick soft tissue, thin over bone
    n_harmonics: int = 4  # of the random deviation functions over the back's length
    y_margin_m: float = 0.02  # start and stop this far inside the back's ends
    sample_rate_hz: float = DEMO_SAMPLE_RATE_HZ

    def __post_init__(self) -> None:
        if not 0.0 <= self.pace_jitter < 1.0:
            raise ImpedanceConfigError(f"pace_jitter={self.pace_jitter}; allowed [0, 1) (pace must stay positive)")
        if self.duration_s <= 0.0:
            raise ImpedanceConfigError(f"duration_s={self.duration_s}; it must be > 0")


@dataclass(frozen=True)
class _Variation:
    """One demonstration's random draw."""

    duration_s: float
    pace: tuple[float, float]
    lateral: FloatArray  # (2, H) Fourier coefficients of g_m
    tilt: FloatArray  # (3, 2, H) of h_m
    force: FloatArray  # (2, H) of the force wander


@dataclass
class SimulatedExpert:
    """Generates demonstrations over ``back`` placed at ``T_world_patient``; ``seed`` fixes every draw."""

    back: BackSurface = field(default_factory=ParametricBack)
    config: ExpertConfig = field(default_factory=ExpertConfig)
    T_world_patient: FloatArray | None = None  # default: ``default_T_world_patient(back.length_m)``
    seed: int = 0
    _draws: list[_Variation] = field(default_factory=list, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.T_world_patient is None:
            self.T_world_patient = default_T_world_patient(self.back.length_m)

    @property
    def T_world_P(self) -> FloatArray:
        """(4, 4) the patient frame P in world."""
        assert self.T_world_patient is not None  # set in __post_init__
        return self.T_world_patient

    def _draw(self, m: int) -> _Variation:
        while len(self._draws) <= m:
            rng = np.random.default_rng([self.seed, len(self._draws)])
            c, H = self.config, self.config.n_harmonics
            split = rng.uniform(0.0, 1.0)
            signs = rng.choice([-1.0, 1.0], 2)
            self._draws.append(
                _Variation(
                    duration_s=c.duration_s * float(np.exp(rng.normal(0.0, c.duration_jitter))),
                    pace=(
                        float(signs[0] * c.pace_jitter * split),
                        float(signs[1] * c.pace_jitter * (1.0 - split) * rng.uniform(0.0, 1.0)),
                    ),
                    lateral=rng.standard_normal((2, H)),
                    tilt=rng.standard_normal((3, 2, H)),
                    force=rng.standard_normal((2, H)),
                )
            )
        return self._draws[m]

    def _unit_series(self, coefficients: FloatArray, y: FloatArray) -> FloatArray:
        """Σ_h (a_h cos(ω_h y) + b_h sin(ω_h y)) / √H: unit variance at every y over the random draws."""
        H = coefficients.shape[-1]
        omega = np.pi * np.arange(1, H + 1) / self.back.length_m  # half a cycle to H/2 cycles over the back
        phase = np.multiply.outer(np.asarray(y, dtype=float), omega)
        return (np.cos(phase) @ coefficients[0] + np.sin(phase) @ coefficients[1]) / np.sqrt(H)

    def _spread(self, pair: tuple[float, float], y: FloatArray) -> FloatArray:
        return pair[0] + (pair[1] - pair[0]) * self.back.bony_weight(y)

    def duration_s(self, m: int) -> float:
        return self._draw(m).duration_s

    def _progress(self, m: int, t_s: FloatArray) -> FloatArray:
        v = self._draw(m)
        tau = np.clip(np.asarray(t_s, dtype=float) / v.duration_s, 0.0, 1.0)
        a1, a2 = v.pace
        return tau + a1 * np.sin(2 * np.pi * tau) / (2 * np.pi) + a2 * np.sin(4 * np.pi * tau) / (4 * np.pi)

    def sweep_y_m(self, progress: FloatArray) -> FloatArray:
        lo, hi = self.config.y_margin_m, self.back.length_m - self.config.y_margin_m
        return lo + (hi - lo) * np.asarray(progress, dtype=float)

    def pose_in_patient(
        self, m: int, t_s: FloatArray, indent: bool = True
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Probe-tip position (T, 3) [m], orientation (T, 3, 3) in P and pressing force (T,) [N] at times t.

        With ``indent`` the tip sits below the skin by force / tissue stiffness (the kinematic demonstration);
        without, on the skin (the hand target of teach mode, where the simulated tissue does the indenting).
        """
        v, c, back = self._draw(m), self.config, self.back
        y = self.sweep_y_m(self._progress(m, np.atleast_1d(t_s)))
        x = back.midline_x_m(y) + self._spread(c.lateral_sigma_m, y) * self._unit_series(v.lateral, y)
        force = c.force_n + c.force_jitter_n * self._unit_series(v.force, y)
        depth = force / self._spread(c.tissue_stiffness_n_per_m, y) if indent else np.zeros_like(y)
        n = back.skin_normal(x, y)
        p = np.column_stack([x, y, back.skin_height_m(x, y)]) - depth[:, None] * n
        z_axis = -n  # the probe axis points into the patient
        sweep = np.array([0.0, 1.0, 0.0])
        y_axis = sweep - (z_axis @ sweep)[:, None] * z_axis
        y_axis /= np.linalg.norm(y_axis, axis=1, keepdims=True)
        R_nominal = np.stack([np.cross(y_axis, z_axis), y_axis, z_axis], axis=-1)
        tilt = self._spread(c.tilt_sigma_rad, y)[:, None] * np.column_stack(
            [self._unit_series(v.tilt[i], y) for i in range(3)]
        )
        return p, exp_map(tilt) @ R_nominal, force

    def guide_trajectory(self, m: int, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The expert's hand at times ``t_s`` (T,) of demonstration m: T_world_probe (T, 4, 4) on the skin, [N]."""
        p, R, force = self.pose_in_patient(m, np.atleast_1d(np.asarray(t_s, dtype=float)), indent=False)
        T_pp = np.tile(np.eye(4), (len(p), 1, 1))
        T_pp[:, :3, :3], T_pp[:, :3, 3] = R, p
        return self.T_world_P @ T_pp, force

    def guide(self, m: int, t_s: float) -> tuple[FloatArray, float]:
        """The expert's hand at ``t_s`` of demonstration m: T_world_probe (4, 4) on the skin, pressing force [N]."""
        T, force = self.guide_trajectory(m, np.array([t_s]))
        return T[0], float(force[0])

    def _world(self, m: int, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        p, R, force = self.pose_in_patient(m, t_s)
        R_wp, t_wp = self.T_world_P[:3, :3], self.T_world_P[:3, 3]
        y = self.sweep_y_m(self._progress(m, t_s))
        x = p[:, 0]
        normal_world = self.back.skin_normal(x, y) @ R_wp.T
        return p @ R_wp.T + t_wp, R_wp @ R, force, normal_world

    def demonstration(self, m: int, robot: str = "kinematic", phantom: str = "parametric-back") -> Demonstration:
        """Demonstration m sampled at 20 Hz straight from the expert's hand pose (no robot dynamics)."""
        rate = self.config.sample_rate_hz
        t = np.arange(int(np.floor(self.duration_s(m) * rate)) + 1) / rate
        p, R, force, normal = self._world(m, t)
        p_plus, R_plus, _, _ = self._world(m, t + _DIFF_STEP_S)
        p_minus, R_minus, _, _ = self._world(m, t - _DIFF_STEP_S)
        velocity = (p_plus - p_minus) / (2 * _DIFF_STEP_S)
        omega = log_map(R_plus @ np.swapaxes(R_minus, 1, 2)) / (2 * _DIFF_STEP_S)
        wrench = np.zeros((len(t), 6))
        wrench[:, :3] = force[:, None] * normal  # the back pushes the probe out along the skin normal
        return Demonstration(
            demo_id=f"demo-{m:03d}",
            time_s=t,
            p_world_probe_m=p,
            R_world_probe=R,
            v_world_probe_m_s=velocity,
            w_world_probe_rad_s=omega,
            wrench_world=wrench,
            provenance=Provenance(
                source="sim-expert",
                robot=robot,
                phantom=phantom,
                operator="simulated expert",
                seed=self.seed,
                created_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            ),
            sample_rate_hz=rate,
            frames=FrameNames(),
        )

    def demonstrations(self, count: int) -> list[Demonstration]:
        return [self.demonstration(m) for m in range(count)]
