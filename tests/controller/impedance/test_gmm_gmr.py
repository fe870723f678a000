"""EM never decreases its objective; GMR (15)–(17) equals the `gmr` package and a hand-written closed form."""

from __future__ import annotations

import gmr
import numpy as np
import pytest

from controller.impedance.errors import FitError
from controller.impedance.gmm import Gmm, GmmConfig, fit_gmm
from controller.impedance.regression import regress


def _demo_like_data(rng: np.random.Generator, m: int = 5, n: int = 200) -> np.ndarray:
    """(d, ξ) samples shaped like aligned demonstrations: time input, 3-D output, mm-level spread."""
    t = np.linspace(0.0, 10.0, n)
    rows = []
    for _ in range(m):
        offset = rng.normal(0.0, 1.0, 3)
        xi = np.column_stack(
            [
                0.02 * np.sin(0.5 * t) + 1e-3 * (1 + t / 5) * offset[0],
                0.04 * t + 1e-3 * offset[1],
                0.01 * np.cos(0.3 * t) + 2e-3 * offset[2],
            ]
        )
        rows.append(np.column_stack([t, xi + 2e-4 * rng.standard_normal(xi.shape)]))
    return np.vstack(rows)


@pytest.mark.parametrize("reg_covar", [0.0, 1e-6, 1e-3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_em_objective_never_decreases(reg_covar: float, seed: int) -> None:
    X = _demo_like_data(np.random.default_rng(seed))
    fit = fit_gmm(X, GmmConfig(n_components=4, reg_covar=reg_covar, tol=1e-10, max_iter=300, seed=seed))
    steps = np.diff(fit.objective_history)
    assert fit.iterations > 5
    assert np.all(steps >= -1e-12 * np.abs(fit.objective_history[1:])), steps.min()
    if reg_covar == 0.0:  # the objective is then the plain log-likelihood
        np.testing.assert_array_equal(fit.objective_history, fit.log_likelihood_history)


def test_em_stops_when_the_average_log_likelihood_gain_is_below_tol() -> None:
    X = _demo_like_data(np.random.default_rng(4))
    fit = fit_gmm(X, GmmConfig())
    assert fit.converged
    steps = np.diff(fit.objective_history)
    assert steps[-1] < 1e-4
    assert np.all(steps[:-1] >= 1e-4)
    assert fit.gmm.log_likelihood(X) == pytest.approx(fit.log_likelihood_history[-1], rel=1e-12)


def test_em_recovers_separated_clusters() -> None:
    rng = np.random.default_rng(5)
    centres = np.array([[0.0, 0.0], [5.0, 5.0], [10.0, 0.0]])
    X = np.vstack([c + rng.normal(0.0, 0.3, (300, 2)) for c in centres])
    gmm = fit_gmm(X, GmmConfig(n_components=3, reg_covar=0.0)).gmm
    order = np.argsort(gmm.means[:, 0])
    np.testing.assert_allclose(gmm.means[order], centres, atol=0.06)
    np.testing.assert_allclose(gmm.priors, 1 / 3, atol=0.01)
    for cov in gmm.covariances:
        np.testing.assert_allclose(cov, 0.09 * np.eye(2), atol=0.025)


def test_em_is_reproducible_for_a_seed() -> None:
    X = _demo_like_data(np.random.default_rng(6))
    a, b = fit_gmm(X, GmmConfig(seed=3)), fit_gmm(X, GmmConfig(seed=3))
    np.testing.assert_array_equal(a.gmm.means, b.gmm.means)


def test_too_few_samples_and_nans_are_refused() -> None:
    with pytest.raises(FitError, match="too few"):
        fit_gmm(np.zeros((20, 4)), GmmConfig(n_components=4))
    X = _demo_like_data(np.random.default_rng(7))
    X[10, 2] = np.nan
    with pytest.raises(FitError, match="NaN"):
        fit_gmm(X)


def _random_gmm(rng: np.random.Generator, K: int, dim: int) -> Gmm:
    covs = []
    for _ in range(K):
        A = rng.standard_normal((dim, dim))
        covs.append(A @ A.T + 0.5 * np.eye(dim))
    priors = rng.uniform(0.2, 1.0, K)
    return Gmm(priors=priors / priors.sum(), means=rng.normal(0.0, 2.0, (K, dim)), covariances=np.array(covs))


def test_gmr_equals_the_gmr_package() -> None:
    rng = np.random.default_rng(8)
    ours = _random_gmm(rng, K=4, dim=4)
    theirs = gmr.GMM(n_components=4, priors=ours.priors, means=ours.means, covariances=ours.covariances)
    queries = np.linspace(-4.0, 4.0, 41)
    result = regress(ours, queries)
    for t, d in enumerate(queries):
        conditional = theirs.condition([0], np.array([d]))
        mvn = conditional.to_mvn()
        np.testing.assert_allclose(result.weights[t], conditional.priors, atol=1e-8)
        np.testing.assert_allclose(result.mean[t], mvn.mean, atol=1e-8, rtol=1e-8)
        np.testing.assert_allclose(result.covariance[t], mvn.covariance, atol=1e-8, rtol=1e-8)
    np.testing.assert_allclose(result.mean, theirs.predict([0], queries[:, None]), atol=1e-8, rtol=1e-8)


def test_gmr_two_component_closed_form() -> None:
    # 2 components, scalar input and scalar output: (16a)–(17) written out by hand.
    priors = np.array([0.3, 0.7])
    means = np.array([[0.0, 1.0], [2.0, -1.0]])
    covs = np.array([[[1.0, 0.5], [0.5, 2.0]], [[0.5, -0.2], [-0.2, 1.0]]])
    gmm = Gmm(priors=priors, means=means, covariances=covs)
    d = 0.8
    pdf = [np.exp(-0.5 * (d - means[k, 0]) ** 2 / covs[k, 0, 0]) / np.sqrt(2 * np.pi * covs[k, 0, 0]) for k in (0, 1)]
    eta = priors * np.array(pdf) / np.sum(priors * np.array(pdf))
    mu = np.array([means[k, 1] + covs[k, 1, 0] / covs[k, 0, 0] * (d - means[k, 0]) for k in (0, 1)])
    sig = np.array([covs[k, 1, 1] - covs[k, 1, 0] ** 2 / covs[k, 0, 0] for k in (0, 1)])
    mean = eta @ mu
    cov = eta @ (sig + mu**2) - mean**2  # (17) as printed
    result = regress(gmm, np.array([d]))
    np.testing.assert_allclose(result.weights[0], eta, atol=1e-12)
    assert result.mean[0, 0] == pytest.approx(mean, abs=1e-12)
    assert result.covariance[0, 0, 0] == pytest.approx(cov, abs=1e-12)


def test_gmr_far_from_every_component_stays_finite() -> None:
    gmm = _random_gmm(np.random.default_rng(9), K=3, dim=3)
    result = regress(gmm, np.array([1e3, -1e3]))
    assert np.all(np.isfinite(result.mean)) and np.all(np.isfinite(result.covariance))
