"""From GMR covariances to physical impedance gains in a safe range, with a damping rule.

The paper sets each gain to the inverse of the covariance (17) of its demonstrated quantity: K_u^P from p_u,
K_u^D from ṗ_u, K_R^P from ωθ (18), K_R^D from ω_E. That inverse is a stiffness *proxy* (units 1/m² etc.) whose
size depends only on how tight the demonstrations were: 10^3–10^4 and far beyond on millimetre spreads, above
what the xArm's admittance mode allows (≤ 2000 N/m, ≤ 20 N·m/rad). So the proxy is mapped:

**Stiffness map (log-affine on eigenvalues).** With S(t) = cov(t)⁻¹ = V diag(s) Vᵀ, each eigenvalue goes
through f(s) = k_min + (k_max − k_min) · (ln s − ln s_lo) / (ln s_hi − ln s_lo), where s_lo and s_hi are
the smallest and largest eigenvalues over the whole profile (all times and axes), and K(t) = V diag(f(s)) Vᵀ.
It is monotone (tighter demonstrations -> stiffer, in the same principal directions), logarithmic because
spreads span decades, and lands exactly in [k_min, k_max]. A profile with no variation in tightness
(s_hi / s_lo < 1 + 1e-9) carries no information about where to be stiff and gets the geometric mean of the range.

**Damping rule.** The learned damping proxy cov(ṗ)⁻¹ is mapped the same way into
[2 ζ_min √(m k_min), 2 ζ_max √(m k_max)]. The damping actually used shares K's principal axes:
d_i = clip(v_iᵀ D_learned v_i, 2 ζ_lo √(m k_i), 2 ζ_max √(m k_i)), D = V diag(d) Vᵀ, with m the apparent mass
(apparent inertia for orientation) below and ζ_lo = ζ_min (1 + margin). Each mode of m ë + D ė + K e = 0 is
then decoupled with damping ratio d_i / (2 √(m k_i)) ∈ [ζ_lo, ζ_max]; the small margin keeps ζ ≥ ζ_min
between schedule samples, where gains are interpolated linearly (a 2 % margin covers stiffness changing by
2× between adjacent samples; the schedule checks this when it is built).

**Apparent mass and inertia.** The controller's outer loop (7) is in acceleration units; its tasks divide
these physical gains by ``APPARENT_MASS_KG`` (translation) and ``APPARENT_INERTIA_KG_M2`` (rotation). With
them the stiffest setting has natural frequency √(2000 / 2) = √(20 / 0.02) ≈ 31.6 rad/s (5 Hz): well below
the 1 kHz control rate and the xArm's 100–250 Hz servo stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from controller.impedance.errors import ImpedanceConfigError

FloatArray = npt.NDArray[np.float64]

APPARENT_MASS_KG = 2.0  # translational mass the outer loop's acceleration gains are scaled by
APPARENT_INERTIA_KG_M2 = 0.02  # rotational inertia, same role for orientation

_FLAT_PROFILE_RATIO = 1.0 + 1e-9


@dataclass(frozen=True)
class ImpedanceGains:
    """Physical impedance gains for (7), world axes, each (3, 3) float64, symmetric positive definite."""

    K_u_P: FloatArray  # [N/m]
    K_u_D: FloatArray  # [N·s/m]
    K_R_P: FloatArray  # [N·m/rad]
    K_R_D: FloatArray  # [N·m·s/rad]

    def stacked(self) -> FloatArray:
        """(4, 3, 3) in the order K_u_P, K_u_D, K_R_P, K_R_D."""
        return np.stack([self.K_u_P, self.K_u_D, self.K_R_P, self.K_R_D])

    @classmethod
    def from_stacked(cls, stacked: FloatArray) -> ImpedanceGains:
        s = np.array(stacked, dtype=np.float64)
        return cls(K_u_P=s[0], K_u_D=s[1], K_R_P=s[2], K_R_D=s[3])


def _check_range(name: str, value: tuple[float, float]) -> None:
    low, high = value
    if not 0.0 < low <= high:
        raise ImpedanceConfigError(f"{name}={value}; it must be (low, high) with 0 < low ≤ high")


@dataclass(frozen=True)
class GainRanges:
    """The safe range the learned gains are mapped into, and the damping rule's parameters."""

    stiffness_n_per_m: tuple[float, float] = (200.0, 2000.0)  # xArm admittance: ≤ 2000 N/m
    rot_stiffness_nm_per_rad: tuple[float, float] = (2.0, 20.0)  # xArm admittance: ≤ 20 N·m/rad
    damping_ratio: tuple[float, float] = (0.7, 1.5)  # ζ_min keeps the loop well damped; ζ_max keeps it lively
    interpolation_margin: float = 0.02
    apparent_mass_kg: float = APPARENT_MASS_KG
    apparent_inertia_kg_m2: float = APPARENT_INERTIA_KG_M2

    def __post_init__(self) -> None:
        _check_range("stiffness_n_per_m", self.stiffness_n_per_m)
        _check_range("rot_stiffness_nm_per_rad", self.rot_stiffness_nm_per_rad)
        _check_range("damping_ratio", self.damping_ratio)
        if self.stiffness_n_per_m[1] > 2000.0 or self.rot_stiffness_nm_per_rad[1] > 20.0:
            raise ImpedanceConfigError(
                f"stiffness ranges {self.stiffness_n_per_m} N/m, {self.rot_stiffness_nm_per_rad} N·m/rad exceed "
                "the xArm admittance limits; allowed: ≤ 2000 N/m and ≤ 20 N·m/rad"
            )
        if not 0.0 <= self.interpolation_margin < 0.5:
            raise ImpedanceConfigError(f"interpolation_margin={self.interpolation_margin}; allowed: [0, 0.5)")
        if self.damping_ratio[0] * (1.0 + self.interpolation_margin) > self.damping_ratio[1]:
            raise ImpedanceConfigError(
                f"damping_ratio={self.damping_ratio} leaves no room for interpolation_margin="
                f"{self.interpolation_margin}; ζ_min·(1+margin) must be ≤ ζ_max"
            )
        if self.apparent_mass_kg <= 0.0 or self.apparent_inertia_kg_m2 <= 0.0:
            raise ImpedanceConfigError(
                f"apparent_mass_kg={self.apparent_mass_kg}, apparent_inertia_kg_m2={self.apparent_inertia_kg_m2}; "
                "both must be > 0"
            )

    def damping_range(self, stiffness: tuple[float, float], mass: float) -> tuple[float, float]:
        z_min, z_max = self.damping_ratio
        return 2.0 * z_min * np.sqrt(mass * stiffness[0]), 2.0 * z_max * np.sqrt(mass * stiffness[1])


@dataclass(frozen=True)
class EigenMap:
    """The log-affine eigenvalue map actually applied: proxy span [s_lo, s_hi] -> [out_lo, out_hi]."""

    proxy_lo: float
    proxy_hi: float
    out_lo: float
    out_hi: float

    def __call__(self, proxy: FloatArray) -> FloatArray:
        if self.proxy_hi / self.proxy_lo < _FLAT_PROFILE_RATIO:
            return np.full_like(proxy, np.sqrt(self.out_lo * self.out_hi))
        u = (np.log(proxy) - np.log(self.proxy_lo)) / (np.log(self.proxy_hi) - np.log(self.proxy_lo))
        return self.out_lo + (self.out_hi - self.out_lo) * np.clip(u, 0.0, 1.0)


def _symmetric_eig(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    values, vectors = np.linalg.eigh(0.5 * (A + np.swapaxes(A, -1, -2)))
    return values, vectors


def _compose(values: FloatArray, vectors: FloatArray) -> FloatArray:
    return np.einsum("...ik,...k,...jk->...ij", vectors, values, vectors)


def map_inverse_covariance(
    covariance: FloatArray, out_range: tuple[float, float], proxy_span: tuple[float, float] | None = None
) -> tuple[FloatArray, EigenMap]:
    """cov (T, 3, 3) -> gains (T, 3, 3) in ``out_range`` by the log-affine map of cov⁻¹'s eigenvalues."""
    values, vectors = _symmetric_eig(covariance)
    if np.any(values <= 0.0):
        raise ImpedanceConfigError("a GMR covariance is not positive definite; the GMM regularisation is too small")
    proxy = 1.0 / values
    lo, hi = proxy_span if proxy_span is not None else (float(proxy.min()), float(proxy.max()))
    eigen_map = EigenMap(proxy_lo=lo, proxy_hi=hi, out_lo=out_range[0], out_hi=out_range[1])
    return _compose(eigen_map(proxy), vectors), eigen_map


def raw_inverse(covariance: FloatArray) -> FloatArray:
    """cov (T, 3, 3) -> cov⁻¹ (T, 3, 3): the paper's unmapped gain proxy, stored in gains.json for reference."""
    values, vectors = _symmetric_eig(covariance)
    return _compose(1.0 / values, vectors)


def apply_damping_rule(
    stiffness: FloatArray, learned_damping: FloatArray, mass: float, ranges: GainRanges
) -> FloatArray:
    """K (T, 3, 3), learned D (T, 3, 3) -> D (T, 3, 3) on K's axes with ζ_i ∈ [ζ_min(1+margin), ζ_max]."""
    k, V = _symmetric_eig(stiffness)
    along_axes = np.einsum("...ik,...ij,...jk->...k", V, learned_damping, V)  # v_iᵀ D v_i
    critical = 2.0 * np.sqrt(mass * k)
    z_lo = ranges.damping_ratio[0] * (1.0 + ranges.interpolation_margin)
    d = np.clip(along_axes, z_lo * critical, ranges.damping_ratio[1] * critical)
    return _compose(d, V)


def closed_loop_damping_ratio(stiffness: FloatArray, damping: FloatArray, mass: float) -> FloatArray:
    """Least damping ratio of m ë + D ė + K e = 0 for each (3, 3) pair in (T, 3, 3) -> (T,).

    Taken from the eigenvalues λ of [[0, I], [−K/m, −D/m]] as min(−Re λ / |λ|), so it is 1 for an overdamped
    loop and needs no assumption that D and K share axes.
    """
    K = np.asarray(stiffness, dtype=np.float64).reshape(-1, 3, 3)
    D = np.asarray(damping, dtype=np.float64).reshape(-1, 3, 3)
    A = np.zeros((len(K), 6, 6))
    A[:, :3, 3:] = np.eye(3)
    A[:, 3:, :3] = -K / mass
    A[:, 3:, 3:] = -D / mass
    lam = np.linalg.eigvals(A)
    return np.asarray(np.min(-lam.real / np.abs(lam), axis=1), dtype=np.float64)


@dataclass(frozen=True)
class GainProfile:
    """Gains at T times: ``table`` (T, 4, 3, 3) in the order K_u_P, K_u_D, K_R_P, K_R_D, and the maps used."""

    table: FloatArray
    maps: dict[str, EigenMap] = field(default_factory=dict)


def gains_from_covariances(
    cov_position: FloatArray,
    cov_velocity: FloatArray,
    cov_orientation: FloatArray,
    cov_angular_velocity: FloatArray,
    ranges: GainRanges | None = None,
) -> GainProfile:
    """GMR covariances (T, 3, 3) of p_u [m²], ṗ_u [m²/s²], ωθ [rad²], ω_E [rad²/s²] -> mapped physical gains."""
    ranges = ranges or GainRanges()
    m, inertia = ranges.apparent_mass_kg, ranges.apparent_inertia_kg_m2
    K_u_P, map_p = map_inverse_covariance(cov_position, ranges.stiffness_n_per_m)
    K_R_P, map_r = map_inverse_covariance(cov_orientation, ranges.rot_stiffness_nm_per_rad)
    D_u, map_v = map_inverse_covariance(cov_velocity, ranges.damping_range(ranges.stiffness_n_per_m, m))
    D_R, map_w = map_inverse_covariance(
        cov_angular_velocity, ranges.damping_range(ranges.rot_stiffness_nm_per_rad, inertia)
    )
    K_u_D = apply_damping_rule(K_u_P, D_u, m, ranges)
    K_R_D = apply_damping_rule(K_R_P, D_R, inertia, ranges)
    table = np.stack([K_u_P, K_u_D, K_R_P, K_R_D], axis=1)
    maps = {"K_u_P": map_p, "K_u_D": map_v, "K_R_P": map_r, "K_R_D": map_w}
    return GainProfile(table=table, maps=maps)
