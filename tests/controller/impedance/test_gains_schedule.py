"""Gain mapping into the safe range, the damping rule (ζ ≥ 0.7 between samples too), and the schedule."""

from __future__ import annotations

import numpy as np
import pytest

from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.gains import (
    APPARENT_INERTIA_KG_M2,
    APPARENT_MASS_KG,
    GainRanges,
    closed_loop_damping_ratio,
    gains_from_covariances,
    map_inverse_covariance,
)
from controller.impedance.schedule import GainSchedule
from controller.impedance.so3 import exp_map


def _rotating_covariances(rng: np.random.Generator, T: int, sigma_scale: float) -> np.ndarray:
    """(T, 3, 3) SPD covariances whose axes turn and whose spreads vary by ~10× over the profile."""
    t = np.linspace(0.0, 1.0, T)
    axes = exp_map(np.column_stack([2.0 * t, np.sin(3 * t), 0.5 * t]) + 0.1 * rng.standard_normal(3))
    sigmas = sigma_scale * np.column_stack([1 + 9 * t**2, 2 + np.sin(6 * t), 1.5 + np.cos(4 * t)])
    return np.einsum("tik,tk,tjk->tij", axes, sigmas**2, axes)


@pytest.fixture
def profile_inputs() -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(11)
    T = 200
    return (
        _rotating_covariances(rng, T, 1e-3),  # position, mm spread [m²]
        _rotating_covariances(rng, T, 5e-3),  # velocity [m²/s²]
        _rotating_covariances(rng, T, 1e-2),  # orientation [rad²]
        _rotating_covariances(rng, T, 3e-2),  # angular velocity [rad²/s²]
    )


def test_stiffness_map_is_monotone_and_lands_in_the_range() -> None:
    sigmas_m = np.array([0.5e-3, 1e-3, 3e-3, 10e-3])
    cov = np.array([np.eye(3) * s**2 for s in sigmas_m])
    K, eigen_map = map_inverse_covariance(cov, (200.0, 2000.0))
    stiffness = K[:, 0, 0]
    assert np.all(np.diff(stiffness) < 0)  # more spread -> softer
    assert stiffness[0] == pytest.approx(2000.0) and stiffness[-1] == pytest.approx(200.0)
    assert eigen_map.proxy_hi == pytest.approx(1 / 0.5e-3**2)  # raw inverse: 4·10^6 "N/m", far beyond 2000
    np.testing.assert_allclose(K[:, 0, 1], 0.0, atol=1e-9)


def test_flat_profile_gets_the_geometric_mean() -> None:
    K, _ = map_inverse_covariance(np.repeat((1e-6 * np.eye(3))[None], 5, axis=0), (200.0, 2000.0))
    np.testing.assert_allclose(K, np.sqrt(200.0 * 2000.0) * np.eye(3)[None].repeat(5, axis=0), rtol=1e-12)


def test_damping_rule_keeps_every_mode_well_damped(profile_inputs: tuple[np.ndarray, ...]) -> None:
    ranges = GainRanges()
    table = gains_from_covariances(*profile_inputs, ranges=ranges).table
    for kp, kd, mass in ((0, 1, APPARENT_MASS_KG), (2, 3, APPARENT_INERTIA_KG_M2)):
        zeta = closed_loop_damping_ratio(table[:, kp], table[:, kd], mass)
        assert zeta.min() >= 0.7 * 1.02 - 1e-9
        K_eig = np.linalg.eigvalsh(table[:, kp])
        assert K_eig.min() >= (200.0 if kp == 0 else 2.0) - 1e-9
        assert K_eig.max() <= (2000.0 if kp == 0 else 20.0) + 1e-9


def test_schedule_stays_well_damped_between_samples(profile_inputs: tuple[np.ndarray, ...]) -> None:
    table = gains_from_covariances(*profile_inputs).table
    schedule = GainSchedule(np.linspace(0.0, 10.0, len(table)), table)
    rng = np.random.default_rng(12)
    samples = [schedule.at(t) for t in rng.uniform(-1.0, 11.0, 2000)]
    zeta_u = closed_loop_damping_ratio(np.array([g.K_u_P for g in samples]), np.array([g.K_u_D for g in samples]), 2.0)
    zeta_r = closed_loop_damping_ratio(
        np.array([g.K_R_P for g in samples]), np.array([g.K_R_D for g in samples]), APPARENT_INERTIA_KG_M2
    )
    assert min(zeta_u.min(), zeta_r.min()) >= 0.7


def test_closed_loop_damping_ratio_matches_the_scalar_formula() -> None:
    k, m = 800.0, 2.0
    for zeta in (0.3, 0.7, 0.95):
        d = 2 * zeta * np.sqrt(m * k)
        assert closed_loop_damping_ratio(k * np.eye(3), d * np.eye(3), m)[0] == pytest.approx(zeta, rel=1e-9)
    assert closed_loop_damping_ratio(k * np.eye(3), 5 * np.sqrt(m * k) * np.eye(3), m)[0] == pytest.approx(1.0)


def _schedule(profile_inputs: tuple[np.ndarray, ...]) -> GainSchedule:
    table = gains_from_covariances(*profile_inputs).table
    progress = np.linspace(0.0, 1.0, len(table)) ** 2
    return GainSchedule(np.linspace(0.0, 10.0, len(table)), table, progress=progress)


def test_lookup_interpolates_holds_and_writes_in_place(profile_inputs: tuple[np.ndarray, ...]) -> None:
    schedule = _schedule(profile_inputs)
    t = schedule.time_s
    mid = schedule.at(0.5 * (t[10] + t[11]))
    np.testing.assert_allclose(mid.K_u_P, 0.5 * (schedule.table[10, 0] + schedule.table[11, 0]), rtol=1e-12)
    np.testing.assert_array_equal(schedule.at(-5.0).K_R_D, schedule.table[0, 3])
    np.testing.assert_array_equal(schedule.at(99.0).K_u_D, schedule.table[-1, 1])
    np.testing.assert_array_equal(schedule.at(t[-1]).K_u_P, schedule.table[-1, 0])
    buffer = schedule.buffer()
    data_address = buffer.data.ctypes.data
    schedule.write_into(3.3, buffer)
    np.testing.assert_array_equal(buffer.data, schedule.at(3.3).stacked())
    assert buffer.data.ctypes.data == data_address and buffer.K_R_P.base is buffer.data


def test_stretching_for_a_slower_scan(profile_inputs: tuple[np.ndarray, ...]) -> None:
    schedule = _schedule(profile_inputs)
    slow = schedule.for_speed(demo_speed_m_s=0.03, scan_speed_m_s=0.003)
    assert slow.duration_s == pytest.approx(100.0)
    for t in (0.0, 1.23, 7.7, 10.0):
        np.testing.assert_allclose(slow.at(10.0 * t).stacked(), schedule.at(t).stacked(), rtol=1e-12)
    np.testing.assert_allclose(schedule.for_duration(40.0).at(20.0).K_u_P, schedule.at(5.0).K_u_P, rtol=1e-12)


def test_progress_lookup(profile_inputs: tuple[np.ndarray, ...]) -> None:
    schedule = _schedule(profile_inputs)
    i = 57
    np.testing.assert_allclose(schedule.at_progress(float(schedule.progress[i])).K_u_P, schedule.table[i, 0])
    no_progress = GainSchedule(schedule.time_s, schedule.table)
    with pytest.raises(ImpedanceConfigError, match="progress"):
        no_progress.at_progress(0.5)


def test_schedule_refuses_unsafe_or_malformed_tables(profile_inputs: tuple[np.ndarray, ...]) -> None:
    table = gains_from_covariances(*profile_inputs).table
    t = np.linspace(0.0, 10.0, len(table))
    too_stiff = table.copy()
    too_stiff[50, 0] = 2500.0 * np.eye(3)
    with pytest.raises(ImpedanceConfigError, match="K_u_P eigenvalues"):
        GainSchedule(t, too_stiff)
    underdamped = table.copy()
    underdamped[80, 1] *= 0.5
    with pytest.raises(ImpedanceConfigError, match=r"damping ratio|K_u_D"):
        GainSchedule(t, underdamped)
    with pytest.raises(ImpedanceConfigError, match="strictly increasing"):
        GainSchedule(t[::-1], table)
    with pytest.raises(ImpedanceConfigError, match="exceed the xArm"):
        GainRanges(stiffness_n_per_m=(200.0, 3000.0))
