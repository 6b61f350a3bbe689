"""Unscented transform of the parameter errors through the exact kinematics.

Scaled sigma points (Julier 2002; Wan & van der Merwe 2000) in the whitened parameter space:
with ``k`` parameters of mean ``mu`` and covariance ``Sigma = L L^T``,
``lambda = alpha^2 (k + kappa) - k`` and the ``2k + 1`` points ``mu`` and
``mu +- sqrt(k + lambda) L_i``, the deviation's mean and covariance are the weighted sums of
the *exact* deviations ``f(e)`` at the points, with weights

    W_m0 = lambda / (k + lambda),  W_c0 = W_m0 + 1 - alpha^2 + beta,  W_i = 1 / (2 (k + lambda)).

The mean is exact for any ``f`` of degree <= 3 and the covariance for degree <= 1 (to
fourth order in the Taylor series of a Gaussian with ``k + kappa = 3``). ``beta`` carries
the inputs' kurtosis: ``beta = K - 1`` with ``K`` the (non-excess) kurtosis of the inputs
(2 for Gaussians); the default takes the mean of the laws' kurtoses
(:func:`law_kurtosis`: 1.8 uniform, 3 normal, 6 Laplace ...). Non-normal laws enter through
their mean, standard deviation and kurtosis only (and their copula correlation as a Pearson
correlation): an approximation, labelled as such by the estimators.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.validation import KinrelError, check_positive
from kinrel.geometry.kinematics import fk_checked
from kinrel.geometry.model import CONST
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.uncertainty.errormodel import ErrorModel, GeneralizedNormal, Mixture, Normal, TruncatedNormal, Uniform

__all__ = ["Unscented", "unscented", "unscented_checked", "exact_deviations_checked", "law_kurtosis",
           "DEFAULT_ALPHA", "DEFAULT_KAPPA"]

#: Default spread: ``alpha = 1, kappa = 0`` puts the points at ``+- sqrt(k)`` standard deviations.
DEFAULT_ALPHA = 1.0
DEFAULT_KAPPA = 0.0


def law_kurtosis(law: Any) -> float:
    """Non-excess kurtosis ``E[(x - m)^4] / sd^4`` of an error law (3 for a normal)."""
    if isinstance(law, Normal):
        return 3.0
    if isinstance(law, Uniform):
        return 1.8
    if isinstance(law, GeneralizedNormal):
        return law.kurtosis
    if isinstance(law, TruncatedNormal):
        return float(law._dist.stats(moments="k")) + 3.0
    if isinstance(law, Mixture):
        w, (m1, m2), (s1, s2) = law.weight, law.means, law.sigmas
        m = law.offset
        c4 = 0.0
        for wi, mi, si in ((w, m1, s1), (1 - w, m2, s2)):
            d = mi - m
            c4 += wi * (d**4 + 6 * d**2 * si**2 + 3 * si**4)
        return c4 / law.std**4
    raise KinrelError(f"law: {type(law).__name__} has no kurtosis")  # pragma: no cover - ErrorModel validates


def exact_deviations_checked(error_model: ErrorModel, qm: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Exact deviations ``(dp, dw)`` (N, 6) at one configuration ``qm`` (n,) (mechanical) for parameter errors E (N, k).

    The elementary chain multiplied out for all N parameter vectors at once (NumPy, (N, 4, 4) per elementary).
    """
    model = error_model.model
    keep = np.zeros(len(model.parameter_names), dtype=bool)
    idx = error_model.indices
    keep[idx] = True
    ch = model.chain(keep)
    col = np.full(len(model.parameter_names), -1, dtype=np.int64)
    col[idx] = np.arange(len(idx))
    E = np.asarray(E, dtype=np.float64)
    N = E.shape[0]
    T = np.broadcast_to(np.eye(4), (N, 4, 4)).copy()
    for e in range(ch.size):
        kind = int(ch.kinds[e])
        if kind == CONST:
            T = T @ ch.consts[ch.const_index[e]]
            continue
        v = np.full(N, ch.values[e] + (qm[ch.joints[e]] if ch.joints[e] >= 0 else 0.0))
        p = int(ch.params[e])
        if p >= 0 and col[p] >= 0:
            v = v + E[:, col[p]]
        if kind < 3:  # translation along axis `kind`: T <- T Tx(v)
            T[:, :3, 3] += T[:, :3, kind] * v[:, None]
            continue
        i, j = ((1, 2), (2, 0), (0, 1))[kind - 3]  # rotation about axis kind - 3 mixes columns i, j
        c, sn = np.cos(v)[:, None], np.sin(v)[:, None]
        ci, cj = T[:, :3, i].copy(), T[:, :3, j].copy()
        T[:, :3, i] = ci * c + cj * sn
        T[:, :3, j] = cj * c - ci * sn
    T0 = fk_checked(model, qm)
    Rt, p0 = T0[:3, :3].T, T0[:3, 3]
    out = np.empty((N, 6))
    out[:, :3] = (T[:, :3, 3] - p0) @ Rt.T
    out[:, 3:] = matrix_to_rotvec(Rt @ T[:, :3, :3])
    return out


@dataclass(frozen=True, eq=False)
class Unscented:
    """Mean and covariance of the deviation by the unscented transform at one configuration.

    Attributes
    ----------
    mean : (6,)      the weighted mean of the exact deviations
    cov : (6, 6)     their weighted covariance (symmetrised; clipped to PSD when the weights make it indefinite)
    points : (2k + 1, k)   the sigma points (parameter errors)
    deviations : (2k + 1, 6)   the exact deviations at them
    alpha, beta, kappa : float   the scaling used
    """

    mean: np.ndarray
    cov: np.ndarray
    points: np.ndarray
    deviations: np.ndarray
    alpha: float
    beta: float
    kappa: float


def unscented(error_model: ErrorModel, q: ArrayLike, *, alpha: float = DEFAULT_ALPHA, beta: float | None = None,
              kappa: float = DEFAULT_KAPPA, limits: Literal["raise", "warn", "ignore"] = "raise") -> Unscented:
    """Unscented transform at one configuration ``q`` (n,) (user convention, rad); see the module text."""
    model = error_model.model
    q = model.check_joints(q, limits=limits)
    if q.ndim != 1:
        raise KinrelError(f"q: expected one configuration of shape ({model.n},), got {q.shape}")
    return unscented_checked(error_model, model.to_mechanical(q), alpha=alpha, beta=beta, kappa=kappa)


def unscented_checked(error_model: ErrorModel, qm: np.ndarray, *, alpha: float = DEFAULT_ALPHA, beta: float | None = None,
                      kappa: float = DEFAULT_KAPPA) -> Unscented:
    """:func:`unscented` at an already-checked *mechanical* configuration ``qm`` (n,)."""
    check_positive(alpha, "alpha")
    k = error_model.size
    lam = alpha**2 * (k + kappa) - k
    if not k + lam > 0:
        raise KinrelError(f"kappa: expected k + kappa > 0 (k = {k} parameters), got kappa = {kappa:g}")
    if beta is None:
        beta = float(np.mean([law_kurtosis(lw) for lw in error_model.laws])) - 1.0 if k else 2.0
    if not math.isfinite(beta):
        raise KinrelError(f"beta: expected a finite number, got {beta}")
    L = error_model.cholesky() * error_model.std[:, None]  # L L^T = Sigma
    c = math.sqrt(k + lam)
    mu = error_model.mean
    pts = np.concatenate([mu[None, :], mu + c * L.T, mu - c * L.T]) if k else mu[None, :]
    Y = exact_deviations_checked(error_model, qm, pts)
    wm = np.full(2 * k + 1, 0.5 / (k + lam))
    wc = wm.copy()
    wm[0] = lam / (k + lam)
    wc[0] = wm[0] + 1 - alpha**2 + beta
    mean = wm @ Y
    d = Y - mean
    cov = (wc[:, None] * d).T @ d
    cov = 0.5 * (cov + cov.T)
    ev, V = np.linalg.eigh(cov)
    if ev[0] < 0:
        cov = (V * np.clip(ev, 0, None)) @ V.T
    return Unscented(mean, cov, pts, Y, float(alpha), float(beta), float(kappa))
