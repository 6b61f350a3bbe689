"""The statistics of repeated measurements: sample covariance, Wishart deviance, normality
tests, and the tests of a measured covariance against a model covariance.

* :class:`NormalityTests` — Shapiro–Wilk, skewness and kurtosis per axis, Mardia's tests.
* :class:`CovarianceTest` — Bartlett-corrected likelihood-ratio test of ``Σ = Σ_model``.
* :class:`EigenvalueTest` — its rotation-invariant form on the principal variances, with a
  Monte Carlo p-value (for measurements in an unregistered frame).

The Wishart deviance ``ν[tr(Σ⁻¹S) − ln det(Σ⁻¹S) − d]`` is the one statistic behind the
likelihood-ratio test here, the goodness of fit of :func:`kinrel.measurement.fit_error_model`
and the held-out scores of the cross-validation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from kinrel._core.display import field_item, summary
from kinrel._core.validation import as_float_array
from kinrel.measurement._common import _readonly

__all__ = ["NormalityTests", "CovarianceTest", "EigenvalueTest"]


def _sample_cov(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (d,), centred samples (n, d) and sample covariance (d, d), n − 1, of samples X (n, d)."""
    mean = X.mean(axis=0)
    Z = X - mean
    return mean, Z, Z.T @ Z / (X.shape[0] - 1)


def _wishart_deviance(sigma: np.ndarray, S: np.ndarray, nu) -> np.ndarray:
    """Wishart deviance ``ν[tr(Σ⁻¹S) − ln det(Σ⁻¹S) − d]`` of sample covariances against Σ.

    Parameters
    ----------
    sigma, S : numpy.ndarray, shape (..., d, d)
        Model and sample covariances.
    nu : float or numpy.ndarray, shape (...)
        Degrees of freedom of each ``S`` (n − 1).

    Returns
    -------
    numpy.ndarray, shape (...)
        The deviances; inf where Σ or Σ⁻¹S has no positive determinant.
    """
    d = S.shape[-1]
    sign = np.linalg.slogdet(sigma)[0]
    out = np.full(sign.shape, np.inf)
    ok = sign > 0
    if np.any(ok):
        B = np.linalg.solve(sigma[ok], S[ok])
        sgn, ld = np.linalg.slogdet(B)
        dev = np.broadcast_to(nu, sign.shape)[ok] * (np.trace(B, axis1=-2, axis2=-1) - ld - d)
        out[ok] = np.where(sgn > 0, dev, np.inf)
    return out


def _blocks(d: int):
    """(name, slice) of the blocks of a d-vector: position (and orientation when d = 6), else all."""
    if d == 6:
        return (("position", slice(0, 3)), ("orientation", slice(3, 6)))
    if d == 3:
        return (("position", slice(0, 3)),)
    return (("all", slice(0, d)),)


@summary(field_item(lambda t: float(np.min(t.shapiro_p)), "shapiro_p_min"), "mardia_skewness_p", "mardia_kurtosis_p")
@dataclass(frozen=True)
class NormalityTests:
    """Univariate and multivariate normality tests of the samples.

    Attributes
    ----------
    shapiro_w, shapiro_p : numpy.ndarray, shape (d,)
        Shapiro–Wilk statistic and p-value per axis.
    skewness, excess_kurtosis : numpy.ndarray, shape (d,)
        Bias-corrected sample skewness and excess kurtosis per axis.
    mardia_skewness, mardia_skewness_p : float
        Mardia's ``b_1,d`` and the p-value of ``n b_1,d / 6 ~ χ²(d(d+1)(d+2)/6)``.
    mardia_kurtosis, mardia_kurtosis_p : float
        Mardia's ``b_2,d`` and the two-sided p-value of its normal approximation.
    """

    shapiro_w: np.ndarray
    shapiro_p: np.ndarray
    skewness: np.ndarray
    excess_kurtosis: np.ndarray
    mardia_skewness: float
    mardia_skewness_p: float
    mardia_kurtosis: float
    mardia_kurtosis_p: float

    def __post_init__(self):
        for f in ("shapiro_w", "shapiro_p", "skewness", "excess_kurtosis"):
            object.__setattr__(self, f, _readonly(as_float_array(getattr(self, f), f, ndim_min=1, finite=False)))
        for f in ("mardia_skewness", "mardia_skewness_p", "mardia_kurtosis", "mardia_kurtosis_p"):
            object.__setattr__(self, f, float(getattr(self, f)))


@summary()
@dataclass(frozen=True)
class CovarianceTest:
    """Likelihood-ratio test of ``Σ = Σ_model`` (mean unknown), Bartlett-corrected.

    ``statistic = ρ ν [tr(Σ0⁻¹S) − ln det(Σ0⁻¹S) − d]`` with ``ν = n − 1`` and
    ``ρ = 1 − (2d² + 3d − 1) / (6ν(d + 1))``, referred to ``χ²(d(d+1)/2)``.
    """

    statistic: float
    df: int
    p_value: float

    def __post_init__(self):
        object.__setattr__(self, "statistic", float(self.statistic))
        object.__setattr__(self, "df", int(self.df))
        object.__setattr__(self, "p_value", float(self.p_value))



@summary()
@dataclass(frozen=True)
class EigenvalueTest:
    """Rotation-invariant test of the principal variances against the model.

    ``statistic = Σ_blocks ν Σ_i (μ_i/λ_i − ln(μ_i/λ_i) − 1)`` with the measured (μ) and
    model (λ) eigenvalues of each block sorted in descending order — the likelihood-ratio
    statistic of ``Σ = Σ_model`` minimised over rotations of the measured covariance. Its
    p-value is the fraction of ``n_mc`` Wishart draws under the model that are at least as
    large.
    """

    statistic: float
    p_value: float
    n_mc: int

    def __post_init__(self):
        object.__setattr__(self, "statistic", float(self.statistic))
        object.__setattr__(self, "p_value", float(self.p_value))
        object.__setattr__(self, "n_mc", int(self.n_mc))


def _normality(X: np.ndarray) -> NormalityTests:
    """Normality tests of samples X (n, d)."""
    n, d = X.shape
    if n >= 3:
        sw = [stats.shapiro(X[:, i]) for i in range(d)]
        sw_w = np.array([s.statistic for s in sw])
        sw_p = np.array([s.pvalue for s in sw])
    else:
        sw_w = sw_p = np.full(d, np.nan)
    skew = stats.skew(X, axis=0, bias=False) if n >= 3 else np.full(d, np.nan)
    kurt = stats.kurtosis(X, axis=0, fisher=True, bias=False) if n >= 4 else np.full(d, np.nan)
    Z = X - X.mean(axis=0)
    S_ml = Z.T @ Z / n
    try:
        Sinv = np.linalg.inv(S_ml)
        G = Z @ Sinv @ Z.T
        b1 = float(np.sum(G ** 3) / n ** 2)
        b2 = float(np.mean(np.diag(G) ** 2))
        df = d * (d + 1) * (d + 2) / 6.0
        p1 = float(stats.chi2.sf(n * b1 / 6.0, df))
        zk = (b2 - d * (d + 2)) / math.sqrt(8.0 * d * (d + 2) / n)
        p2 = float(2.0 * stats.norm.sf(abs(zk)))
    except np.linalg.LinAlgError:
        b1 = b2 = p1 = p2 = float("nan")
    return NormalityTests(sw_w, sw_p, skew, kurt, b1, p1, b2, p2)


def _cov_lrt(S: np.ndarray, M: np.ndarray, n: int) -> CovarianceTest:
    """The likelihood-ratio test of sample covariance S (n samples) against the model M."""
    d = S.shape[0]
    nu = n - 1
    df = d * (d + 1) // 2
    lam = float(_wishart_deviance(M, S, nu))
    if not math.isfinite(lam):
        return CovarianceTest(float("inf"), df, 0.0)
    rho = 1.0 - (2 * d * d + 3 * d - 1) / (6.0 * nu * (d + 1))
    stat = max(rho, 0.0) * lam
    return CovarianceTest(stat, df, float(stats.chi2.sf(stat, df)))


def _normality_reasons(normal: NormalityTests, alpha: float, shapiro_reason: str) -> list[str]:
    """Why samples are not normal: a Mardia p-value < alpha, or a Shapiro–Wilk p-value < alpha/d
    (Bonferroni; ``shapiro_reason`` is formatted with ``axes``, the axes concerned)."""
    reasons = []
    if (np.isfinite(normal.mardia_skewness_p) and normal.mardia_skewness_p < alpha) or (
            np.isfinite(normal.mardia_kurtosis_p) and normal.mardia_kurtosis_p < alpha):
        reasons.append("not multivariate normal (Mardia)")
    low = np.flatnonzero(normal.shapiro_p < alpha / normal.shapiro_p.size)
    if low.size:
        reasons.append(shapiro_reason.format(axes=", ".join(str(i) for i in low)))
    return reasons


def _eigen_stat(S: np.ndarray, lam_model: list[np.ndarray], nu: float, blocks) -> np.ndarray:
    """Statistic for covariances S (..., d, d)."""
    tot = 0.0
    for (_, b), lam in zip(blocks, lam_model):
        mu = np.linalg.eigvalsh(S[..., b, b])[..., ::-1]
        r = np.clip(mu / lam, 1e-300, None)
        tot = tot + nu * np.sum(r - np.log(r) - 1.0, axis=-1)
    return tot


def _eigenvalue_test(S: np.ndarray, M: np.ndarray, lam_model: list[np.ndarray], n: int, blocks, n_mc: int,
                     rng: np.random.Generator) -> EigenvalueTest:
    """The eigenvalue test of sample covariance S (n samples) against the model M, whose
    block eigenvalues (descending) are ``lam_model``; p-value from ``n_mc`` Wishart draws."""
    nu = float(n - 1)
    stat = float(_eigen_stat(S, lam_model, nu, blocks))
    L = np.linalg.cholesky(0.5 * (M + M.T))
    draws = rng.standard_normal((n_mc, n, S.shape[0])) @ L.T
    draws -= draws.mean(axis=1, keepdims=True)
    Sd = np.einsum("bni,bnj->bij", draws, draws) / nu
    null = _eigen_stat(Sd, lam_model, nu, blocks)
    return EigenvalueTest(stat, float((1 + np.sum(null >= stat)) / (n_mc + 1)), n_mc)
