"""Gaussian densities: fitting with an eigenvalue floor, log densities, ellipsoid volumes.

Fit (paper §3): mean μ = sample mean; covariance Σ = sample covariance, eigendecomposed
Σ = V diag(λ) Vᵀ with every λ raised to at least ``var_floor`` (so a direction the training data
never varies in — e.g. depth at a side view — does not make the density infinitely narrow).

Negative log density: ½ (x−μ)ᵀ Σ⁻¹ (x−μ) + ½ log det(2πΣ).

The missing-part density (paper §5) is uniform over the ellipsoid {y : (y−μ)ᵀΣ⁻¹(y−μ) ≤ r²}
with r² the χ²_d quantile holding ``mass`` (default 99%) of the Gaussian; its volume is
V = π^{d/2} / Γ(d/2 + 1) · r^d · sqrt(det Σ).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import special

__all__ = ["fit_gaussian", "floor_covariance", "neg_log_density", "log_ellipsoid_volume"]


def floor_covariance(cov: np.ndarray, var_floor: float) -> np.ndarray:
    """Raise the eigenvalues of a symmetric matrix (d, d) to at least ``var_floor``."""
    cov = (cov + cov.T) / 2
    lam, vec = np.linalg.eigh(cov)
    lam = np.maximum(lam, var_floor)
    return (vec * lam) @ vec.T


def fit_gaussian(x: np.ndarray, *, var_floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Fit a Gaussian to samples ``x`` (n, d); return mean (d,) and floored covariance (d, d)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"need at least 2 samples of shape (n, d), got {x.shape}")
    mu = x.mean(axis=0)
    cov = np.cov(x, rowvar=False, bias=False).reshape(x.shape[1], x.shape[1])
    return mu, floor_covariance(cov, var_floor)


def neg_log_density(x: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """−log N(x; μ, Σ) for x (..., d); returns (...)."""
    d = mu.shape[0]
    if d == 0:
        return np.zeros(np.shape(x)[:-1])
    diff = x - mu
    sol = np.linalg.solve(cov, diff.reshape(-1, d).T).T.reshape(diff.shape)
    _, logdet = np.linalg.slogdet(2 * np.pi * cov)
    return 0.5 * np.sum(diff * sol, axis=-1) + 0.5 * logdet


def log_ellipsoid_volume(cov: np.ndarray, *, mass: float = 0.99) -> float:
    """log volume of the ellipsoid holding ``mass`` of N(·, cov) (cov (d, d))."""
    d = cov.shape[0]
    _, logdet = np.linalg.slogdet(cov)
    return _log_unit_ellipsoid_volume(float(mass), d) + 0.5 * float(logdet)


@lru_cache(maxsize=64)
def _log_unit_ellipsoid_volume(mass: float, d: int) -> float:
    """log volume of the ellipsoid holding ``mass`` of the standard normal in d dimensions.
    Cached: the χ² quantile costs about 0.1 ms a call, and loading a model asks for the same
    few (mass, d) pairs a thousand times. The quantile is 2 · P⁻¹(d/2, mass), P the regularised
    lower incomplete gamma function: what ``scipy.stats.chi2.ppf`` computes, to the last bit,
    without importing ``scipy.stats`` (0.6 s, a third of a command's start-up)."""
    r2 = 2.0 * special.gammaincinv(d / 2, mass)
    return float(d / 2 * np.log(np.pi) - special.gammaln(d / 2 + 1) + d / 2 * np.log(r2))
