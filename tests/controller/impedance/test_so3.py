"""Exponential coordinates (18): log inverts exp to 1e-9 everywhere, including θ ≈ 0 and θ ≈ π."""

from __future__ import annotations

import numpy as np
import pytest

from controller.impedance.so3 import exp_map, log_about, log_map, log_sequence, mean_rotation, skew, vee


def _random_axes(rng: np.random.Generator, n: int) -> np.ndarray:
    axes = rng.standard_normal((n, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(18)


def _rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Independent closed form R = I + sin θ S(ω) + (1 − cos θ) S(ω)²."""
    theta = np.linalg.norm(rotvec)
    if theta == 0.0:
        return np.eye(3)
    S = skew(rotvec / theta)
    return np.eye(3) + np.sin(theta) * S + (1.0 - np.cos(theta)) * S @ S


def test_exp_matches_rodrigues(rng: np.random.Generator) -> None:
    rotvecs = _random_axes(rng, 50) * rng.uniform(0.0, np.pi, (50, 1))
    for rotvec, R in zip(rotvecs, exp_map(rotvecs), strict=True):
        np.testing.assert_allclose(R, _rodrigues(rotvec), atol=1e-14)


@pytest.mark.parametrize(
    "angles",
    [
        "uniform",
        np.array([0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-4]),
        np.pi - np.array([1e-4, 1e-6, 1e-9, 1e-12]),
    ],
    ids=["uniform", "near-zero", "near-pi"],
)
def test_log_inverts_exp(rng: np.random.Generator, angles: object) -> None:
    n = 400
    thetas = rng.uniform(0.0, np.pi, n) if isinstance(angles, str) else np.resize(np.asarray(angles), n)
    rotvecs = _random_axes(rng, n) * thetas[:, None]
    recovered = log_map(exp_map(rotvecs))
    np.testing.assert_allclose(recovered, rotvecs, atol=1e-9, rtol=0.0)


def test_exp_inverts_log_at_exactly_pi(rng: np.random.Generator) -> None:
    # At θ = π, ω and −ω are the same rotation: only exp∘log is unique there.
    axes = _random_axes(rng, 100)
    R = exp_map(np.pi * axes)
    rotvecs = log_map(R)
    np.testing.assert_allclose(np.linalg.norm(rotvecs, axis=1), np.pi, atol=1e-9)
    np.testing.assert_allclose(exp_map(rotvecs), R, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", rotvecs / np.pi, axes)), 1.0, atol=1e-9)


def test_log_of_random_rotations_round_trips(rng: np.random.Generator) -> None:
    # Random rotation matrices from QR of Gaussian matrices, an independent sampler from scipy's.
    mats = []
    for _ in range(200):
        Q, Rr = np.linalg.qr(rng.standard_normal((3, 3)))
        Q = Q @ np.diag(np.sign(np.diag(Rr)))
        mats.append(Q if np.linalg.det(Q) > 0 else -Q)
    R = np.array(mats)
    np.testing.assert_allclose(exp_map(log_map(R)), R, atol=1e-12)


def test_sequence_through_pi_stays_on_one_branch() -> None:
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    thetas = np.linspace(2.8, 3.6, 81)  # crosses π, where the principal log jumps to the opposite side
    R = exp_map(thetas[:, None] * axis)
    principal = log_map(R)
    assert np.max(np.linalg.norm(np.diff(principal, axis=0), axis=1)) > 5.0  # the jump the branch fix removes
    unwrapped = log_sequence(R)
    np.testing.assert_allclose(unwrapped, thetas[:, None] * axis, atol=1e-9)
    np.testing.assert_allclose(exp_map(unwrapped), R, atol=1e-12)


def test_sequence_through_identity_and_past_two_pi() -> None:
    axis = np.array([0.0, 0.0, 1.0])
    thetas = np.linspace(-1.0, 7.5, 171)  # passes θ = 0 (sign change) and θ = 2π (identity again)
    R = exp_map(thetas[:, None] * axis)
    np.testing.assert_allclose(log_sequence(R, start_near=thetas[0] * axis), thetas[:, None] * axis, atol=1e-9)


def test_log_about_reference_gives_world_axis_perturbations(rng: np.random.Generator) -> None:
    R_ref = exp_map(np.array([np.pi - 1e-3, 0.2, 0.0]))  # a probe pointing down: near θ = π in world
    xi = 0.05 * rng.standard_normal((30, 3))
    R = exp_map(xi) @ R_ref
    np.testing.assert_allclose(log_about(R, R_ref), xi, atol=1e-12)
    np.testing.assert_allclose(mean_rotation(np.repeat(R_ref[None], 5, axis=0)), R_ref, atol=1e-12)


def test_vee_inverts_skew(rng: np.random.Generator) -> None:
    v = rng.standard_normal(3)
    np.testing.assert_allclose(vee(skew(v)), v, atol=0.0)
    np.testing.assert_allclose(skew(v) @ np.array([1.0, 0.0, 0.0]), np.cross(v, [1.0, 0.0, 0.0]))
