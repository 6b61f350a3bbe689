"""Beyond first order: R from the second-order moments and the validity indicator of the first-order R.

* :func:`second_order` (estimator ``second_order``): R of the domain under the Gaussian with
  the second-order (quadratic-model) mean and covariance of the deviation
  (:func:`kinrel.uncertainty.propagate_second_order`), by the exact quadrature of
  :func:`~kinrel.reliability.analytic.gaussian.probability`, then corrected for skew: each
  interval row of the domain (box faces, W,P,R bounds, a cylinder's height, ...) whose
  projection of the quadratic model is skewed gets its exact marginal under that model
  (a quadratic form in Gaussians, by Gil-Pelaez inversion of its characteristic function)
  and R is scaled by the ratio to the Gaussian marginal. The skewness and excess kurtosis
  are reported per tool axis.
* :func:`validity`, :func:`first_order_validity`, :func:`first_order_shift_batch`: the
  per-pose indicator of whether the first-order R can be trusted, computed without Monte
  Carlo (see :data:`TRUST_SHIFT`, :data:`TRUST_SKEW`; docs/beyond-first-order.md has the
  measured threshold).
"""
from __future__ import annotations

import time
import warnings
import weakref
from typing import Any

import numpy as np

from kinrel._core.validation import KinrelWarning
from kinrel.reliability.analytic.gaussian import probability
from kinrel.reliability.options import SAMPLING_OPTIONS, estimator
from kinrel.reliability.problem import Problem, ReliabilityResult
from kinrel.uncertainty.secondorder import SecondOrder, propagate_second_order_checked

__all__ = ["second_order", "quadratic_interval_probability", "skew_corrected_reliability", "first_order_validity",
           "first_order_shift_batch", "envelope_warning", "validity", "half_sizes", "EPSILON", "TRUST_SHIFT", "TRUST_SKEW", "ROW_SKEW_MIN"]

#: Gauss-Legendre rules (24 and 12 points per panel) of the quadratic-form inversion.
_GL_RULES = tuple(np.polynomial.legendre.leggauss(n) for n in (24, 12))
#: Rows whose quadratic-model skewness is below this keep their Gaussian marginal (no correction).
ROW_SKEW_MIN = 0.01
#: The accuracy the envelope stands for: first-order R within EPSILON of the exact R.
EPSILON = 1e-3
#: Validity threshold on ``|R_second - R_first|`` (the skew-corrected second-order R of
#: :func:`second_order` against the first-order R, i.e. the estimated first-order error):
#: above it the first-order R is not trusted. Half of :data:`EPSILON`, as a margin; checked on
#: the FANUC grid of ``benchmarks/bench_beyond_first_order.py`` against exact Monte Carlo
#: (docs/beyond-first-order.md: no pose off by more than EPSILON was marked trusted).
TRUST_SHIFT = 0.5 * EPSILON
#: Validity guard on the skew the row correction does not see: the largest
#: ``|skewness_k| * sd_k / half_size_k`` over the deviation axes (the skewness weighted by the
#: axis's spread relative to the domain's half-size along it) must not exceed it.
TRUST_SKEW = 0.05


def _whitened(so: SecondOrder, errors: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c (6,), A (6, k), B (6, k, k)) of the quadratic model in whitened parameters u (e = mu + L u, L L^T = Sigma)."""
    mu = errors.mean
    L = errors.cholesky() * errors.std[:, None]
    J, H = so.jacobian, so.hessian
    c = J @ mu + 0.5 * np.einsum("i,kij,j->k", mu, H, mu)
    A = (J + np.einsum("kij,j->ki", H, mu)) @ L
    B = L.T @ H @ L
    return c, A, B


def quadratic_interval_probability(c0: float, b: np.ndarray, Bg: np.ndarray, lo: float, hi: float) -> float:
    """P(lo <= q <= hi) for ``q = c0 + b . u + 1/2 u^T Bg u``, ``u ~ N(0, I)``: exact (Gil-Pelaez inversion).

    With ``Bg = Q diag(lam) Q^T`` and ``beta = Q^T b`` the characteristic function is
    ``exp(i t c0) prod_j (1 - i t lam_j)^(-1/2) exp(-t^2 beta_j^2 / (2 (1 - i t lam_j)))`` and
    ``F(x) = 1/2 - 1/pi int_0^inf Im(exp(-i t x) phi(t)) / t dt``: composite Gauss-Legendre where
    phi decays like a Gaussian, scipy.integrate.quad for (nearly) pure quadratic forms; to about 1e-6
    (a KinrelWarning above 1e-5).
    """
    lam, Q = np.linalg.eigh(0.5 * (Bg + Bg.T))
    beta2 = (Q.T @ b) ** 2
    sd = float(np.sqrt(beta2.sum() + 0.5 * np.sum(lam**2)))
    if sd == 0.0:
        m = c0
        return float(lo <= m <= hi)

    def log_envelope(t: float) -> float:  # log(|phi(t)| / t)
        tl2 = (t * lam) ** 2
        return float(np.sum(-0.25 * np.log1p(tl2) - t * t * beta2 / (2.0 * (1.0 + tl2))) - np.log(t))

    T = 4.0 / sd
    while log_envelope(T) > -32.0 and T < 512.0 / sd:  # |phi(t)| / t < 1e-14 beyond T
        T *= 2.0
    smooth = log_envelope(T) <= -32.0
    mean = c0 + 0.5 * float(np.sum(lam))

    def phi_over_t(t: np.ndarray) -> np.ndarray:  # phi(t) / t without the exp(-i t x) factor
        z = 1.0 - 1j * np.multiply.outer(t, lam)
        return np.exp(1j * t * c0 + np.sum(-0.5 * np.log(z) - np.multiply.outer(t * t, beta2) / (2.0 * z), axis=-1)) / t

    rules = []
    if smooth:  # composite Gauss-Legendre on [0, T]: 16 panels of 24 points, and of 12 for the error estimate
        edges = np.linspace(0.0, T, 17)
        mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
        for xg, wg in _GL_RULES:
            t = (mid[:, None] + half[:, None] * xg[None, :]).ravel()
            rules.append((t, phi_over_t(t) * (half[:, None] * wg[None, :]).ravel()))

    def cdf(x: float) -> float:
        if abs(x - mean) > 40.0 * sd:  # beyond 40 sd even a chi-square(1) tail is below 1e-13
            return 1.0 if x > mean else 0.0
        if smooth:
            fine, coarse = (float(np.sum((np.exp(-1j * t * x) * w).imag)) for t, w in rules)
            val, err = fine, abs(fine - coarse)
        else:  # a (nearly) pure quadratic form: slow power-law decay, adaptive quadrature
            from scipy.integrate import quad  # only here: the assess path imports scipy.special alone

            def f(t: float) -> float:
                if t == 0.0:
                    return mean - x  # the limit of Im(exp(-i t x) phi(t)) / t
                return float((np.exp(-1j * t * x) * phi_over_t(np.array([t]))[0]).imag)

            val, err = quad(f, 0.0, np.inf, limit=400, epsabs=1e-11, epsrel=1e-9, full_output=1)[:2]
        if err > 1e-5:
            warnings.warn(f"second_order: the quadratic-form probability has an integration error {err:.1e}", KinrelWarning,
                          stacklevel=3)
        return min(max(0.5 - val / np.pi, 0.0), 1.0)

    up = cdf(hi) if np.isfinite(hi) else 1.0
    down = cdf(lo) if np.isfinite(lo) else 0.0
    return max(up - down, 0.0)


def skew_corrected_reliability(domain: Any, so: SecondOrder, errors: Any, r_gauss: float) -> tuple[float, dict[str, Any]]:
    """R with the interval rows' marginals taken from the quadratic model itself (see :func:`second_order`).

    ``R = R_gauss * prod_rows P_quad(row) / P_gauss(row)`` over the domain's interval rows
    (:func:`~kinrel.reliability.analytic.linearise.linearize`), ``P_quad`` the exact
    probability of the row under the quadratic model (:func:`quadratic_interval_probability`),
    ``P_gauss`` that of the Gaussian with the same two moments. Exact when the skew sits in
    rows that are independent of the rest of the domain (or in one binding row); an
    approximation otherwise; quadratic blocks (balls, discs, cones) keep their Gaussian form.
    """
    from scipy.special import ndtr

    from kinrel.reliability.analytic.linearise import linearize

    _, rows = linearize(domain)
    c, A, B = _whitened(so, errors)
    factor, used = 1.0, []
    for r in rows:
        g = np.asarray(r.g, float)
        c0, b, Bg = float(g @ c), g @ A, np.einsum("k,kab->ab", g, B)
        m = c0 + 0.5 * float(np.trace(Bg))
        v = float(b @ b + 0.5 * np.sum(Bg * Bg))
        if v <= 0:
            continue
        sd = np.sqrt(v)
        k3 = float(np.trace(Bg @ Bg @ Bg) + 3.0 * b @ Bg @ b)
        if abs(k3) / sd**3 < ROW_SKEW_MIN:  # hardly any skew along this row: its Gaussian marginal stands
            continue
        pg = float((ndtr((r.hi - m) / sd) if np.isfinite(r.hi) else 1.0) - (ndtr((r.lo - m) / sd) if np.isfinite(r.lo) else 0.0))
        if pg < 1e-12 or pg > 1.0 - 1e-12:  # the row is (almost) never or always met: nothing to correct
            continue
        pq = quadratic_interval_probability(c0, b, Bg, float(r.lo), float(r.hi))
        factor *= pq / pg
        used.append({"row": g.tolist(), "gaussian": pg, "quadratic": pq})
    return float(min(max(r_gauss * factor, 0.0), 1.0)), {"rows": used, "factor": factor}


def half_sizes(domain: Any) -> np.ndarray:
    """Half-sizes (6,) of the domain along each deviation axis from 0 (the smaller of the two sides; inf if unbounded).

    Probed on a log grid of 1e-9 .. 10 (m or rad) along +-e_k (steps of 20 %); 0 when
    the zero deviation itself is outside.
    """
    key = id(domain)
    hit = _HALF_SIZES.get(key)
    if hit is not None and hit[0]() is domain:
        return hit[1].copy()
    out = _probe_half_sizes(domain)
    if len(_HALF_SIZES) >= 64:
        _HALF_SIZES.clear()
    try:
        _HALF_SIZES[key] = (weakref.ref(domain), out)
    except TypeError:  # not weakly referenceable: not cached
        pass
    return out.copy()


#: id(domain) -> (weak reference, half-sizes): domains are immutable, a map probes each once.
_HALF_SIZES: dict[int, tuple[Any, np.ndarray]] = {}


def _probe_half_sizes(domain: Any) -> np.ndarray:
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
    r2g = float(probability(problem.domain, so.mean, so.cov, rtol=rtol, atol=atol).reliability)
    r2 = skew_corrected_reliability(problem.domain, so, problem.errors, r2g)[0]
    r1 = float(probability(problem.domain, so.first_mean, so.first_cov, rtol=rtol, atol=atol).reliability)
    out = validity(r1, r2, so.skewness, so.std, half_sizes(problem.domain))
    out.update(first_order_reliability=r1, second_order_reliability=r2)
    return out


def first_order_shift_batch(errors: Any, domain: Any, q: np.ndarray, r_first: np.ndarray) -> np.ndarray:
    """Skew-corrected second-order R minus first-order R at configurations ``q`` (m, n) (user convention, checked).

    The maps' envelope layer (:func:`validity` on each cell, its shift part): the Gaussian
    second-order R of all cells in one batch, the skew correction cell by cell.
    """
    from kinrel.reliability.analytic.gaussian import probability_batch

    so = propagate_second_order_checked(errors, errors.model.to_mechanical(q))
    r2 = np.array(probability_batch(domain, so.mean, so.cov).reliability, dtype=float)
    for i in range(q.shape[0]):
        one = SecondOrder(so.pose[i], so.jacobian[i], so.hessian[i], so.first_mean[i], so.first_cov[i], so.mean[i],
                          so.cov[i], so.cumulant3[i], so.cumulant4[i], so.names)
        r2[i] = skew_corrected_reliability(domain, one, errors, float(r2[i]))[0]
    return r2 - np.asarray(r_first, dtype=float)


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
def second_order(problem: Problem, *, rtol: float = 1e-9, atol: float = 1e-14,
                 skew_correction: bool = True) -> ReliabilityResult:
    """R under the Gaussian with the second-order (quadratic-model) moments of the deviation: an approximation, labelled.

    Parameters
    ----------
    problem : Problem
        All-normal error model; any domain except a Predicate.
    rtol, atol : float
        Accuracy of the Gaussian quadrature (as for ``analytic``).
    skew_correction : bool
        Take the marginal of each skewed interval row of the domain exactly from the
        quadratic model (:func:`skew_corrected_reliability`); False: R of the Gaussian with
        the second-order moments.

    The sampling options (``samples``, ``seed``, ...) are accepted and ignored, as for ``analytic``.

    Returns
    -------
    ReliabilityResult
        ``exact=False``, ``model="second-order (quadratic) model"``; ``details`` holds the
        first-order R, the Gaussian (uncorrected) R, the rows corrected, the moments (mean
        shift, sigmas, skewness and excess kurtosis per tool
        axis) and the validity indicator of the first-order R (:func:`validity`).
    """
    problem.errors.require_gaussian("the second_order estimator")
    t0 = time.perf_counter()
    errors = problem.errors
    qm = problem.model.to_mechanical(problem.q)
    so = propagate_second_order_checked(errors, qm)
    res = probability(problem.domain, so.mean, so.cov, rtol=rtol, atol=atol)
    first = probability(problem.domain, so.first_mean, so.first_cov, rtol=rtol, atol=atol)
    r_gauss = float(res.reliability)
    R, skew = skew_corrected_reliability(problem.domain, so, errors, r_gauss) if skew_correction else (r_gauss, None)
    details: dict[str, Any] = {"first_order_reliability": float(first.reliability), "gaussian_reliability": r_gauss,
                               "error_estimate": float(res.error), "skew_correction": skew, **_moment_details(so)}
    details["validity"] = validity(float(first.reliability), R, so.skewness, so.std, half_sizes(problem.domain))
    notes = ("approximation: the deviation's quadratic Taylor model in the parameter errors (exact Hessian, Gaussian "
             "inputs; cubic and higher terms left out); R of the Gaussian with its mean and covariance"
             + (", each skewed interval row's marginal taken exactly from the quadratic model (R scaled by the ratio; "
                "balls, discs and cones keep the Gaussian form)" if skew_correction else "")
             + "; the orientation domain is read to first order as for analytic",)
    elapsed = time.perf_counter() - t0
    return ReliabilityResult(
        method="second_order", reliability=R, failure_probability=float(res.failure_probability),
        position_reliability=float(res.position_reliability), orientation_reliability=float(res.orientation_reliability),
        elapsed_s=elapsed, exact=False, model="second-order (quadratic) model", target=problem.name,
        notes=notes, details=details,
    )
