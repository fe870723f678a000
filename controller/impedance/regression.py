"""Gaussian mixture regression, eqs. (15)–(17): the distribution of ξ given the input d.

For every query d, each component k gives the conditional Gaussian N(μ_k|d, Σ_k|d) of (16b)–(16c), weighted by
η_k(d) of (16a). Their mixture (15) is summarised by one Gaussian with the mixture's mean μ_d = Σ η_k μ_k|d and
covariance (17), which is evaluated in the algebraically equal, cancellation-free form
Σ_k η_k (Σ_k|d + (μ_k|d − μ_d)(μ_k|d − μ_d)ᵀ): positions are ~0.5 m while their spread is ~1 mm, and the
printed form of (17) subtracts two numbers of size 0.25 m² to get one of size 1e-6 m².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.special import logsumexp

from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.gmm import Gmm

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class GmrResult:
    """The regression at T query points: mean (T, O), covariance (T, O, O) of (17), weights η (T, K) of (16a)."""

    inputs: FloatArray  # (T, I)
    mean: FloatArray  # (T, O)
    covariance: FloatArray  # (T, O, O)
    weights: FloatArray  # (T, K)


def regress(gmm: Gmm, inputs: FloatArray, n_inputs: int = 1) -> GmrResult:
    """Condition ``gmm`` on its first ``n_inputs`` dimensions at ``inputs`` (T,) or (T, I); returns (15)–(17)."""
    if not 1 <= n_inputs < gmm.dim:
        raise ImpedanceConfigError(f"n_inputs={n_inputs}; it must be between 1 and {gmm.dim - 1} for this GMM")
    d = np.asarray(inputs, dtype=np.float64).reshape(-1, n_inputs)
    i, o = slice(0, n_inputs), slice(n_inputs, gmm.dim)
    n_out = gmm.dim - n_inputs
    K = gmm.n_components
    log_weights = np.empty((len(d), K))
    cond_means = np.empty((K, len(d), n_out))
    cond_covs = np.empty((K, n_out, n_out))
    for k in range(K):
        mu, cov = gmm.means[k], gmm.covariances[k]
        cov_dd, cov_xd = cov[i, i], cov[o, i]
        gain = np.linalg.solve(cov_dd, cov_xd.T).T  # Σ_ξd Σ_dd⁻¹, (O, I)
        cond_means[k] = mu[o] + (d - mu[i]) @ gain.T  # (16b)
        cond_covs[k] = cov[o, o] - gain @ cov_xd.T  # (16c)
        L = np.linalg.cholesky(cov_dd)
        z = np.linalg.solve(L, (d - mu[i]).T)
        log_weights[:, k] = (
            np.log(gmm.priors[k])
            - 0.5 * np.sum(z * z, axis=0)
            - np.sum(np.log(np.diag(L)))
            - 0.5 * n_inputs * np.log(2.0 * np.pi)
        )
    # (16a) normalised in log space, so queries far from every component still get finite weights.
    weights = np.exp(log_weights - logsumexp(log_weights, axis=1, keepdims=True))
    mean = np.einsum("tk,ktj->tj", weights, cond_means)
    spread = cond_means - mean[None]  # (K, T, O)
    covariance = np.einsum("tk,kij->tij", weights, cond_covs) + np.einsum("tk,kti,ktj->tij", weights, spread, spread)
    covariance = 0.5 * (covariance + covariance.transpose(0, 2, 1))
    return GmrResult(inputs=d, mean=mean, covariance=covariance, weights=weights)
