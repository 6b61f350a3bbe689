"""The ``unscented`` estimator: R under the Gaussian with the unscented-transform moments.

The mean and covariance of the deviation come from the scaled unscented transform of the
parameter errors through the *exact* kinematics (:func:`kinrel.uncertainty.unscented`:
``2k + 1`` forward kinematics); R is then the exact Gaussian quadrature of
:func:`~kinrel.reliability.analytic.gaussian.probability`. Any law of the error model is
accepted through its mean, standard deviation and kurtosis (``beta``), and correlations
as Pearson correlations; skew and kurtosis of the *deviation* are not kept (the result is
labelled an approximation).
"""
from __future__ import annotations

import time

from kinrel.reliability.analytic.gaussian import probability
from kinrel.reliability.options import SAMPLING_OPTIONS, estimator
from kinrel.reliability.problem import Problem, ReliabilityResult
from kinrel.uncertainty.sigmapoints import DEFAULT_ALPHA, DEFAULT_KAPPA, unscented_checked

__all__ = ["unscented"]


@estimator("unscented", ignores=SAMPLING_OPTIONS)
def unscented(problem: Problem, *, rtol: float = 1e-9, atol: float = 1e-14, alpha: float = DEFAULT_ALPHA,
              beta: float | None = None, kappa: float = DEFAULT_KAPPA) -> ReliabilityResult:
    """R of the Gaussian with the unscented mean and covariance of the deviation: an approximation, labelled.

    Parameters
    ----------
    problem : Problem
        Any error laws; any domain except a Predicate.
    rtol, atol : float
        Accuracy of the Gaussian quadrature (as for ``analytic``).
    alpha, beta, kappa : float
        Scaled sigma points: spread ``sqrt(alpha^2 (k + kappa))`` standard deviations
        (default ``alpha = 1, kappa = 0``: ``sqrt(k)``); ``beta`` the kurtosis weight of the
        centre point (default: the laws' mean kurtosis - 1, 2 for normal laws).

    The sampling options (``samples``, ``seed``, ...) are accepted and ignored, as for ``analytic``.

    Returns
    -------
    ReliabilityResult
        ``exact=False``, ``model="unscented transform"``; ``details`` holds the moments, the
        scaling and the number of forward kinematics.
    """
    t0 = time.perf_counter()
    qm = problem.model.to_mechanical(problem.q)
    ut = unscented_checked(problem.errors, qm, alpha=alpha, beta=beta, kappa=kappa)
    res = probability(problem.domain, ut.mean, ut.cov, rtol=rtol, atol=atol)
    elapsed = time.perf_counter() - t0
    notes = ["approximation: R of the Gaussian with the unscented-transform mean and covariance of the exact "
             "deviation (skew and kurtosis of the deviation ignored)"]
    if not problem.errors.is_gaussian:
        notes.append("non-normal laws enter through their mean, standard deviation and kurtosis only")
    return ReliabilityResult(
        method="unscented", reliability=float(res.reliability), failure_probability=float(res.failure_probability),
        position_reliability=float(res.position_reliability), orientation_reliability=float(res.orientation_reliability),
        elapsed_s=elapsed, exact=False, model="unscented transform", target=problem.name, notes=tuple(notes),
        details={"error_estimate": float(res.error), "mean": ut.mean.tolist(), "cov": ut.cov.tolist(),
                 "alpha": ut.alpha, "beta": ut.beta, "kappa": ut.kappa, "model_evaluations": int(ut.points.shape[0])},
    )
