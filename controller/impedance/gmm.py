"""Gaussian mixture over (d, ξ), eq. (14), fitted by expectation–maximisation.

Initialisation: k-means (k-means++ seeding, scipy) on the standardised data; the clusters give the first
priors, means and covariances.

Regularisation: each covariance has an inverse-Wishart-type prior p(Σ_k) ∝ exp(−½ tr(Ψ Σ_k⁻¹)) with
Ψ = reg_covar · (n / K) · diag(var X). Its M-step is Σ_k = (S_k + Ψ) / N_k, which adds reg_covar · var(X) to
each dimension of a component that holds its average share n/K of the data, and keeps a component from
collapsing onto a few samples. Because the prior is fixed during the run, EM increases the *penalised*
log-likelihood monotonically (proof as for plain EM); that is the objective whose per-sample gain
is compared with ``tol`` (the paper's 1e-4 on "the increase of the average log-likelihood"). With
``reg_covar = 0`` the objective is the plain average log-likelihood.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.cluster.vq import kmeans2
from scipy.special import logsumexp

from controller.impedance.errors import FitError, ImpedanceConfigError

FloatArray = npt.NDArray[np.float64]

_VAR_FLOOR = 1e-12  # [data units²] a column with no spread at all still gets a positive-definite prior


@dataclass(frozen=True)
class GmmConfig:
    """EM settings; the defaults are the paper's (K = 4, stop below 1e-4 average log-likelihood gain)."""

    n_components: int = 4
    tol: float = 1e-4  # stop when the average (penalised) log-likelihood gains less than this per iteration
    reg_covar: float = 1e-6  # relative covariance regularisation, see the module docstring
    max_iter: int = 500
    kmeans_iter: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_components < 1:
            raise ImpedanceConfigError(f"n_components={self.n_components}; it must be ≥ 1")
        if not self.tol > 0.0:
            raise ImpedanceConfigError(f"tol={self.tol}; it must be > 0")
        if self.reg_covar < 0.0:
            raise ImpedanceConfigError(f"reg_covar={self.reg_covar}; it must be ≥ 0")
        if self.max_iter < 1:
            raise ImpedanceConfigError(f"max_iter={self.max_iter}; it must be ≥ 1")


@dataclass(frozen=True)
class Gmm:
    """π_k (K,), μ_k (K, D), Σ_k (K, D, D) of (14); dimension 0.. of the data in the order it was fitted."""

    priors: FloatArray
    means: FloatArray
    covariances: FloatArray

    @property
    def n_components(self) -> int:
        return int(self.priors.shape[0])

    @property
    def dim(self) -> int:
        return int(self.means.shape[1])

    def component_log_pdf(self, X: FloatArray) -> FloatArray:
        """(n, D) -> (n, K): log N(x_n; μ_k, Σ_k)."""
        return _component_log_pdf(X, self.means, self.covariances)

    def log_likelihood(self, X: FloatArray) -> float:
        """Average log-likelihood (1/n) Σ_n log Σ_k π_k N(x_n; μ_k, Σ_k)."""
        return float(np.mean(logsumexp(self.component_log_pdf(X) + np.log(self.priors), axis=1)))


@dataclass(frozen=True)
class GmmFit:
    """A fitted mixture and how EM got there."""

    gmm: Gmm
    objective_history: FloatArray  # (iterations+1,) average penalised log-likelihood, after init and each step
    log_likelihood_history: FloatArray  # (iterations+1,) average plain log-likelihood, same instants
    iterations: int
    converged: bool
    config: GmmConfig = field(repr=False)


def _component_log_pdf(X: FloatArray, means: FloatArray, covariances: FloatArray) -> FloatArray:
    n, dim = X.shape
    out = np.empty((n, means.shape[0]))
    for k, (mu, cov) in enumerate(zip(means, covariances, strict=True)):
        try:
            L = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError as exc:
            raise FitError(f"component {k} covariance is not positive definite; raise reg_covar") from exc
        z = np.linalg.solve(L, (X - mu).T)
        log_det = 2.0 * np.sum(np.log(np.diag(L)))
        out[:, k] = -0.5 * (np.sum(z * z, axis=0) + dim * np.log(2.0 * np.pi) + log_det)
    return out


def _prior_scale(X: FloatArray, config: GmmConfig) -> FloatArray:
    variance = np.maximum(X.var(axis=0), _VAR_FLOOR)
    return np.diag(config.reg_covar * (len(X) / config.n_components) * variance)


def _log_prior(covariances: FloatArray, psi: FloatArray) -> float:
    if not psi.any():
        return 0.0
    return float(-0.5 * sum(np.trace(np.linalg.solve(cov, psi)) for cov in covariances))


def _m_step(X: FloatArray, resp: FloatArray, psi: FloatArray) -> Gmm:
    nk = resp.sum(axis=0) + 10.0 * np.finfo(np.float64).eps
    means = (resp.T @ X) / nk[:, None]
    covariances = np.empty((len(nk), X.shape[1], X.shape[1]))
    for k in range(len(nk)):
        diff = X - means[k]
        scatter = (resp[:, k, None] * diff).T @ diff
        covariances[k] = (scatter + psi) / nk[k]
        covariances[k] = 0.5 * (covariances[k] + covariances[k].T)
    return Gmm(priors=nk / nk.sum(), means=means, covariances=covariances)


def _kmeans_responsibilities(X: FloatArray, config: GmmConfig) -> FloatArray:
    scale = np.sqrt(np.maximum(X.var(axis=0), _VAR_FLOOR))
    Z = (X - X.mean(axis=0)) / scale
    rng = np.random.default_rng(config.seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an empty cluster is handled below, not warned about
        _, labels = kmeans2(Z, config.n_components, iter=config.kmeans_iter, minit="++", rng=rng)
    resp = np.zeros((len(X), config.n_components))
    resp[np.arange(len(X)), labels] = 1.0
    empty = np.flatnonzero(resp.sum(axis=0) == 0)
    if empty.size:
        # Re-seed an empty cluster with the samples farthest from their centroid (rare; keeps K components).
        far = np.argsort(-np.linalg.norm(Z - Z.mean(axis=0), axis=1))
        for k, idx in zip(empty, far[: empty.size], strict=True):
            resp[idx] = 0.0
            resp[idx, k] = 1.0
    return resp


def fit_gmm(X: FloatArray, config: GmmConfig | None = None) -> GmmFit:
    """Fit (14) to samples X (n, D) by EM from a k-means start; stops on ``config.tol`` or ``max_iter``."""
    config = config or GmmConfig()
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise FitError(f"GMM data must be (n, D); got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise FitError("GMM data contain NaN or infinite values")
    n_params = 1 + X.shape[1] + X.shape[1] * (X.shape[1] + 1) // 2
    if len(X) < config.n_components * n_params:
        raise FitError(
            f"{len(X)} samples are too few for n_components={config.n_components} in dimension {X.shape[1]}; "
            f"each component has {n_params} parameters, so at least {config.n_components * n_params} are needed"
        )
    psi = _prior_scale(X, config)
    gmm = _m_step(X, _kmeans_responsibilities(X, config), psi)
    objectives, likelihoods = [], []
    converged = False
    iterations = 0
    for iterations in range(config.max_iter + 1):
        weighted = gmm.component_log_pdf(X) + np.log(gmm.priors)
        log_norm = logsumexp(weighted, axis=1)
        likelihoods.append(float(np.mean(log_norm)))
        objectives.append(likelihoods[-1] + _log_prior(gmm.covariances, psi) / len(X))
        if iterations > 0 and objectives[-1] - objectives[-2] < config.tol:
            converged = True
            break
        if iterations == config.max_iter:
            break
        gmm = _m_step(X, np.exp(weighted - log_norm[:, None]), psi)
    return GmmFit(
        gmm=gmm,
        objective_history=np.array(objectives),
        log_likelihood_history=np.array(likelihoods),
        iterations=iterations,
        converged=converged,
        config=config,
    )
