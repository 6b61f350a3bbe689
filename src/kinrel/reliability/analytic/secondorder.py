"""Beyond first order: R from the second-order moments and the validity indicator of the first-order R.

* :func:`second_order` (estimator ``second_order``): R of the domain under the Gaussian with
  the second-order (quadratic-model) mean and covariance of the deviation
  (:func:`kinrel.uncertainty.propagate_second_order`), by the exact quadrature of
  :func:`~kinrel.reliability.analytic.gaussian.probability`. The skewness and excess
  kurtosis of the quadratic model are reported per tool axis, not used in R (a skew
  correction of R was tried -- a Gauss-Hermite mixture along the most curved parameter
  direction -- and dropped: with a few nodes it is far off where the conditional R changes
  sharply along that direction; see docs/beyond-first-order.md).
* :func:`validity`: the per-pose indicator of whether the first-order R can be trusted,
  computed without Monte Carlo (see :data:`TRUST_SHIFT`, :data:`TRUST_SKEW`).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from kinrel.reliability.analytic.gaussian import probability
from kinrel.reliability.options import SAMPLING_OPTIONS, estimator
from kinrel.reliability.problem import Problem, ReliabilityResult
from kinrel.uncertainty.secondorder import SecondOrder, propagate_second_order_checked

__all__ = ["second_order", "first_order_validity", "envelope_warning", "validity", "half_sizes", "TRUST_SHIFT", "TRUST_SKEW"]

#: Validity threshold on ``|R_second - R_first|`` (first-order R against the R of the
#: Gaussian with the second-order moments): above it, the first-order R is not trusted. Calibrated on the FANUC grid of
#: ``benchmarks/bench_beyond_first_order.py`` against exact Monte Carlo (docs/beyond-first-order.md).
TRUST_SHIFT = 2e-4
#: Validity threshold on the largest |skewness| of a deviation component, relative to the
#: tolerance: a component counts when its second-order sd is at least 10 % of the domain's
#: smallest half-size (``skew * sd / half_size``).
TRUST_SKEW = 0.05

def half_sizes(domain: Any) -> np.ndarray:
    """Half-sizes (6,) of the domain along each deviation axis from 0 (the smaller of the two sides; inf if unbounded).

    Probed on a log grid of 1e-9 .. 10 (m or rad) along +-e_k (steps of 20 %); 0 when
    the zero deviation itself is outside.
    """
    grid = np.geomspace(1e-9, 10.0, 120)
    X = np.zeros((12, grid.size, 6))
    for k in range(6):
        X[2 * k, :, k] = grid
        X[2 * k + 1, :, k] = -grid
    inside = np.asarray(domain.contains(X.reshape(-1, 6))).reshape(12, grid.size)
    if not bool(np.asarray(domain.contains(np.zeros((1, 6))))[0]):
        return np.zeros(6)
    out = np.empty(12)
    for r in range(12):
        bad = np.nonzero(~inside[r])[0]
        out[r] = np.inf if bad.size == 0 else (grid[bad[0] - 1] if bad[0] > 0 else 0.0)
    return np.minimum(out[0::2], out[1::2])


def validity(r_first: float, r_second: float, skewness: np.ndarray, sd: np.ndarray,
             halves: np.ndarray | None = None) -> dict[str, Any]:
    """The first-order validity indicator of one pose (no Monte Carlo).

    Trusted when ``|r_second - r_first| <= TRUST_SHIFT`` and, if the domain's half-sizes are
    known, ``max_k |skew_k| * sd_k / half_k <= TRUST_SKEW``.
    """
    shift = float(r_second - r_first)
    skew_rel = None
    if halves is not None:
        h = np.asarray(halves, float)
        ok = np.isfinite(h) & (h > 0)
        skew_rel = float(np.max(np.abs(skewness[ok]) * sd[ok] / h[ok])) if np.any(ok) else 0.0
    trusted = abs(shift) <= TRUST_SHIFT and (skew_rel is None or skew_rel <= TRUST_SKEW)
    return {"trusted": bool(trusted), "r_shift": shift, "skew_relative": skew_rel,
            "max_abs_skewness": float(np.max(np.abs(skewness))), "threshold_shift": TRUST_SHIFT,
            "threshold_skew": TRUST_SKEW}


def first_order_validity(problem: Problem, *, rtol: float = 1e-9, atol: float = 1e-14) -> dict[str, Any]:
    """The validity indicator (:func:`validity`) of the first-order R at a problem's pose, without Monte Carlo.

    Returns the indicator's dict plus ``first_order_reliability`` and ``second_order_reliability``.
    For an error model with non-normal laws (no first-order Gaussian R) ``trusted`` is None.
    """
    if not problem.errors.is_gaussian:
        return {"trusted": None, "reason": "non-normal laws"}
    qm = problem.model.to_mechanical(problem.q)
    so = propagate_second_order_checked(problem.errors, qm)
    r2 = float(probability(problem.domain, so.mean, so.cov, rtol=rtol, atol=atol).reliability)
    r1 = float(probability(problem.domain, so.first_mean, so.first_cov, rtol=rtol, atol=atol).reliability)
    out = validity(r1, r2, so.skewness, so.std, half_sizes(problem.domain))
    out.update(first_order_reliability=r1, second_order_reliability=r2)
    return out


def envelope_warning(v: dict[str, Any]) -> str | None:
    """The one-line warning for a pose outside the first-order envelope (None inside it)."""
    if v.get("trusted") is not False:
        return None
    skew = "" if v.get("skew_relative") is None else f", skew x sd / half-size {v['skew_relative']:.3f} (limit {TRUST_SKEW:g})"
    return (f"outside the first-order envelope: second-order R - first-order R = {v['r_shift']:+.2e} "
            f"(limit {TRUST_SHIFT:g}){skew}; check with --method mc or cv")


def _moment_details(so: SecondOrder) -> dict[str, Any]:
    return {
        "mean_shift": so.mean_shift.tolist(),
        "position_sigma_m": so.std[:3].tolist(),
        "orientation_sigma_rad": so.std[3:].tolist(),
        "first_order_position_sigma_m": np.sqrt(np.clip(np.diag(so.first_cov)[:3], 0, None)).tolist(),
        "skewness": so.skewness.tolist(),
        "excess_kurtosis": so.excess_kurtosis.tolist(),
    }


@estimator("second_order", ignores=SAMPLING_OPTIONS)
def second_order(problem: Problem, *, rtol: float = 1e-9, atol: float = 1e-14) -> ReliabilityResult:
    """R under the Gaussian with the second-order (quadratic-model) moments of the deviation: an approximation, labelled.

    Parameters
    ----------
    problem : Problem
        All-normal error model; any domain except a Predicate.
    rtol, atol : float
        Accuracy of the Gaussian quadrature (as for ``analytic``).

    The sampling options (``samples``, ``seed``, ...) are accepted and ignored, as for ``analytic``.

    Returns
    -------
    ReliabilityResult
        ``exact=False``, ``model="second-order (quadratic) model"``; ``details`` holds the
        first-order R, the moments (mean shift, sigmas, skewness and excess kurtosis per tool
        axis) and the validity indicator of the first-order R (:func:`validity`).
    """
    problem.errors.require_gaussian("the second_order estimator")
    t0 = time.perf_counter()
    errors = problem.errors
    qm = problem.model.to_mechanical(problem.q)
    so = propagate_second_order_checked(errors, qm)
    res = probability(problem.domain, so.mean, so.cov, rtol=rtol, atol=atol)
    first = probability(problem.domain, so.first_mean, so.first_cov, rtol=rtol, atol=atol)
    R = float(res.reliability)
    details: dict[str, Any] = {"first_order_reliability": float(first.reliability), "error_estimate": float(res.error),
                               **_moment_details(so)}
    details["validity"] = validity(float(first.reliability), R, so.skewness, so.std, half_sizes(problem.domain))
    notes = ("approximation: R of the Gaussian with the mean and covariance of the deviation's quadratic Taylor model "
             "in the parameter errors (exact Hessian, Gaussian inputs); cubic and higher terms, and the skew and "
             "kurtosis of the deviation, are left out; the orientation domain is read to first order as for analytic",)
    elapsed = time.perf_counter() - t0
    return ReliabilityResult(
        method="second_order", reliability=R, failure_probability=float(res.failure_probability),
        position_reliability=float(res.position_reliability), orientation_reliability=float(res.orientation_reliability),
        elapsed_s=elapsed, exact=False, model="second-order (quadratic) model", target=problem.name,
        notes=notes, details=details,
    )
