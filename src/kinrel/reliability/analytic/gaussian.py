"""Exact probability that a Gaussian pose deviation lies in a tolerance domain.

Under the first-order model the pose deviation ``x = (dp, dw)`` (see
``docs/DEVELOPING.md``) is ``N(mean, cov)``. :func:`probability` computes
``R = P(x in Omega)`` to numerical precision for every domain of :mod:`kinrel.domains`
except :class:`~kinrel.domains.Predicate`, with an error estimate, and reports beside it
the paper's approximations (product ``R_P R_O``, ``F_chi2_6(h^2)``, worst-case
stack-up), each labelled as such. :func:`probability_batch` evaluates many poses.

Orientation geometry is first order (see
:func:`~kinrel.reliability.analytic.linearise.linearize`): the W,P,R (ZYX) angles of the
deviation rotation are ``dw``, the tilt of the tool axis is ``|P_perp dw|``, the rotation
angle ``|dw|``. Position geometry is exact. The layers below: ``linearise`` (domain ->
first-order blocks), ``engine`` (which kernel for which blocks), ``kernels`` (Numba
quadratures), ``rules`` (quadrature rules).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import chdtr

import kinrel.domains as dom
from kinrel._core.display import estimate, field_item, summary
from kinrel._core.validation import KinrelError, as_float_array, check_positive
from kinrel.reliability.analytic.engine import Joint, Moments, engine, marginals, moments
from kinrel.reliability.analytic.kernels import batch_kernel, quad_h2
from kinrel.reliability.analytic.linearise import Quad, Row, linearize
from kinrel.reliability.analytic.rules import CHORD_SIZES, gl_levels, sphere_levels

__all__ = ["AnalyticResult", "BatchResult", "probability", "probability_batch"]


# ----------------------------------------------------------------------------- inputs
def _embed_moments(mean: ArrayLike, cov: ArrayLike, batch: bool) -> tuple[np.ndarray, np.ndarray]:
    if not batch:
        fast = _embed_one(mean, cov)
        if fast is not None:
            return fast
    m = as_float_array(mean, "mean", ndim_min=1 + batch)
    S = as_float_array(cov, "cov", ndim_min=2 + batch)
    k = m.shape[-1]
    if k not in (2, 3, 6):
        raise KinrelError(f"mean: expected trailing size 6 (dp, dw), 3 (dp) or 2 (planar dx, dy), got shape {m.shape}")
    if S.shape[-2:] != (k, k):
        raise KinrelError(f"cov: expected trailing shape ({k}, {k}) to match mean, got shape {S.shape}")
    if not batch and (m.ndim != 1 or S.ndim != 2):
        raise KinrelError(f"mean: expected shape (k,) and cov (k, k) for one pose, got {m.shape} and {S.shape}")
    if batch and m.shape[:-1] != S.shape[:-2]:
        raise KinrelError(f"cov: batch shape {S.shape[:-2]} does not match mean's {m.shape[:-1]}")
    scale = np.max(np.abs(S), axis=(-1, -2), keepdims=True)
    asym = np.max(np.abs(S - np.swapaxes(S, -1, -2)), axis=(-1, -2), keepdims=True)
    if np.any(asym > 1e-9 * np.maximum(scale, 1e-300)):
        raise KinrelError("cov: expected a symmetric matrix, got an asymmetric one")
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    ev = np.linalg.eigvalsh(S)
    if np.any(ev[..., 0] < -1e-9 * np.maximum(ev[..., -1], 1e-300)):
        bad = float(np.min(ev[..., 0]))
        raise KinrelError(f"cov: expected a positive semi-definite matrix, got an eigenvalue {bad:.3g}")
    m6 = np.zeros(m.shape[:-1] + (6,))
    S6 = np.zeros(S.shape[:-2] + (6, 6))
    m6[..., :k] = m
    S6[..., :k, :k] = S
    return m6, S6



def _embed_one(mean: ArrayLike, cov: ArrayLike) -> tuple[np.ndarray, np.ndarray] | None:
    """The one-pose case of :func:`_embed_moments` (finite, symmetric, PSD moments of size 2,
    3 or 6; the same arrays) in a few whole-array operations; None for anything it does not
    accept, which the general code then reports. (Plain NumPy: a compiled check cost half a
    second of every first run for microseconds per call.)"""
    try:
        m = np.asarray(mean, dtype=np.float64)
        S = np.asarray(cov, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    k = m.shape[0] if m.ndim == 1 else 0
    if k not in (2, 3, 6) or S.shape != (k, k):
        return None
    A = np.abs(S)
    scale = A.max()
    if not (np.isfinite(scale) and np.isfinite(m).all()) or np.abs(S - S.T).max() > 1e-9 * max(scale, 1e-300):
        return None  # (a NaN entry makes the maximum NaN)
    m6 = np.zeros(6)
    S6 = np.zeros((6, 6))
    m6[:k] = m
    S6[:k, :k] = 0.5 * (S + S.T)
    ev = np.linalg.eigvalsh(S6[:k, :k])
    if ev[0] < -1e-9 * max(ev[-1], 1e-300):
        return None
    return m6, S6


# ----------------------------------------------------------------------------- approximations
def _h2(quads: list[Quad], rows: list[Row], forms: Moments) -> float:
    """The paper's h^2 from the constraints' marginal forms (:func:`~.engine.moments`)."""
    h2 = np.inf
    for q in quads:
        lam, delta, t, _ = forms[id(q)]
        h2 = min(h2, quad_h2(lam, delta, float(t), 2.0))
    for r in rows:
        m, v = forms[id(r)]
        if not (r.lo <= m <= r.hi):
            return 0.0
        if v > 0:
            h2 = min(h2, (min(r.hi - m, m - r.lo) ** 2) / v)
    return h2


def _worst_case(quads: list[Quad], rows: list[Row], mu: np.ndarray, W: np.ndarray) -> float:
    """1.0 if the whole stack-up box mu +- W lies in the (convex, first-order) domain."""
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T
    X = mu + signs * W
    ok = np.ones(len(X), bool)
    for q in quads:
        y = (X @ q.P.T - q.c) @ q.Ah.T
        ok &= np.sum(y * y, axis=1) <= 1.0
    for r in rows:
        v = X @ r.g
        ok &= (v >= r.lo) & (v <= r.hi)
    return float(np.all(ok))


# ----------------------------------------------------------------------------- results
@summary("method", estimate("R", "reliability", half_width="error"), field_item("position_reliability", "R_position", fmt="prob"),
         field_item("orientation_reliability", "R_orientation", fmt="prob"))
@dataclass(frozen=True, eq=False)
class AnalyticResult:
    """Analytic reliability of one pose.

    Attributes
    ----------
    reliability : float
        Exact (to the stated ``error``) P(x in Omega) for x ~ N(mean, cov) with the
        first-order orientation geometry (see :func:`linearize`).
    failure_probability : float
        ``1 - reliability``, computed directly where the method allows (relative accuracy
        in the far tail).
    error : float
        Absolute error estimate (quadrature refinement difference, QMC 3 standard errors,
        plus the bound on dropped negligible constraints).
    method : str
        ``"gen-chi2"`` (polar closed form), ``"chord-quadrature"``, ``"gauss-legendre"``,
        ``"genz-qmc"``, ``"normal"``, ``"product"`` (exactly uncorrelated parts),
        ``"union-bound"`` (all failure probabilities together below 1e-20),
        ``"deterministic"``, ``"empty"``.
    position_reliability, orientation_reliability : float
        The same for the position-only and orientation-only constraints (1.0 if none; NaN
        when there are no such constraints because the domain couples both).
    product_approximation : float
        APPROXIMATION: ``position_reliability * orientation_reliability`` (exact only when
        the two are uncorrelated); NaN for coupled domains.
    mahalanobis_h2 : float
        The paper's ``h^2`` (section 6.4): the squared Mahalanobis distance from the mean to
        the boundary of Omega (0 if the mean is outside).
    chi2_approximation : float
        APPROXIMATION (paper section 6.4): ``F_chi2_6(h^2)``.
    worst_case : float or None
        APPROXIMATION: deterministic stack-up, 1.0 if the box ``mean +- k sigma-sum`` of the
        per-parameter contributions lies inside Omega, else 0.0; None without contributions.
    worst_case_deviation : numpy.ndarray (6,) or None
        The stack-up half-widths ``k * sum_j |C_ij|``.
    """

    reliability: float
    failure_probability: float
    error: float
    method: str
    position_reliability: float
    orientation_reliability: float
    product_approximation: float
    mahalanobis_h2: float
    chi2_approximation: float
    worst_case: float | None = None
    worst_case_deviation: np.ndarray | None = None

    @property
    def approximations(self) -> dict:
        """The labelled approximations (name -> value)."""
        return {
            "product R_P*R_O": self.product_approximation,
            "chi2_6(h^2) Mahalanobis": self.chi2_approximation,
            "worst-case stack-up": self.worst_case,
        }


@summary(field_item("reliability", "R"), field_item(lambda b: float(np.max(b.error)) if b.error.size else None, "max_error"))
@dataclass(frozen=True, eq=False)
class BatchResult:
    """Analytic reliabilities of a batch of poses (arrays of the batch shape).

    Attributes
    ----------
    reliability, failure_probability, error : numpy.ndarray
        As in :class:`AnalyticResult`.
    fast : numpy.ndarray of bool
        Whether the pose went through the compiled fast path (else the general engine).
    """

    reliability: np.ndarray
    failure_probability: np.ndarray
    error: np.ndarray
    fast: np.ndarray


def _finish(pin: float, pf: float) -> tuple[float, float]:
    """(R, 1 - R), each from the directly computed probability that keeps its precision."""
    return (pin, pf) if pin < 0.5 else (1.0 - pf, pf)


def probability(
    domain: dom.Domain,
    mean: ArrayLike,
    cov: ArrayLike,
    *,
    rtol: float = 1e-9,
    atol: float = 1e-14,
    contributions: ArrayLike | None = None,
    sensitivity: ArrayLike | None = None,
    sigma: ArrayLike | None = None,
    k_sigma: float = 3.0,
    seed: int = 0,
) -> AnalyticResult:
    """Exact probability that a Gaussian pose deviation lies in ``domain``.

    Parameters
    ----------
    domain : kinrel.domains.Domain
        Any domain except :class:`~kinrel.domains.Predicate`.
    mean : array_like, shape (6,), (3,) or (2,)
        Mean deviation ``(dp, dw)`` (m, rad); ``(3,)`` = position only, ``(2,)`` = planar
        ``(dx, dy)``; missing coordinates are exactly zero.
    cov : array_like, shape (k, k)
        Covariance matching ``mean``; positive semi-definite, singular allowed (handled by
        eigendecomposition, no jitter).
    rtol, atol : float
        Target relative (to min(R, 1 - R)) and absolute accuracy of the quadratures.
    contributions : array_like (6, m), optional
        Per-parameter 1-sigma deviation contributions ``J diag(sigma)`` (from the
        propagation layer), for the worst-case stack-up.
    sensitivity, sigma : array_like (6, m) and (m,), optional
        Alternative to ``contributions``.
    k_sigma : float
        Multiple of sigma for the worst case (3).
    seed : int
        Seed of the randomised lattice (only for the general correlated QMC path), 0 by
        default as everywhere in kinrel: the analytic value is a deterministic function of
        its inputs, within ``error``.

    Returns
    -------
    AnalyticResult

    Notes
    -----
    Methods, all exact up to the reported error: one quadratic block (sphere, ellipsoid,
    cone, geodesic ball, circle, coupled) -> generalised chi-square by a polar
    decomposition whose radial part is closed form (chi-square CDF/SF or Gaussian
    moments), on spectrally convergent sphere rules refined until converged; a disc with
    one correlated interval (cylinder) -> 1-D Gauss-Legendre with the chord and the
    conditional normal in closed form; interval rows (boxes, angle boxes) -> sequential
    conditioning with iterated Gauss-Legendre (rank <= 3); joint position x orientation
    with correlation -> sequential conditioning on a randomised lattice (Genz) with a
    3-standard-error estimate. Constraints whose marginal failure probabilities together
    are below 1e-9 of the largest are dropped (the bound is added to ``error``); exactly
    uncorrelated position and orientation parts are multiplied.
    """
    m6, S6 = _embed_moments(mean, cov, batch=False)
    rtol = check_positive(rtol, "rtol")
    atol = check_positive(atol, "atol")
    quads, rows = linearize(domain)
    qp = [q for q in quads if q.group == "p"]
    rp = [r for r in rows if r.group == "p"]
    qo = [q for q in quads if q.group == "o"]
    ro = [r for r in rows if r.group == "o"]
    mixed = any(q.group == "m" for q in quads)
    forms = moments(quads, rows, m6, S6)
    cache = marginals(quads, rows, m6, S6, rtol, atol, forms)
    joint: Joint = {}
    resP = engine(qp, rp, m6, S6, rtol, atol, seed, cache, joint, forms)
    resO = engine(qo, ro, m6, S6, rtol, atol, seed, cache, joint, forms)
    RP, FP = _finish(resP[0], resP[1])
    RO, FO = _finish(resO[0], resO[1])
    if not mixed and np.all(S6[:3, 3:] == 0.0):
        pin, pf = resP[0] * resO[0], FP + FO - FP * FO
        R, F = _finish(pin, pf)
        err, method = resP[2] + resO[2], "product" if (qp or rp) and (qo or ro) else (resP[3] if (qp or rp) else resO[3])
    else:
        pin, pf, err, method = engine(quads, rows, m6, S6, rtol, atol, seed, cache, joint, forms)
        R, F = _finish(pin, pf)
    if not (qp or rp) and mixed:
        RP = float("nan")
    if not (qo or ro) and mixed:
        RO = float("nan")
    h2 = _h2(quads, rows, forms)
    wc, W = None, None
    if contributions is not None or sensitivity is not None:
        if contributions is None:
            J = as_float_array(sensitivity, "sensitivity", tail=(None,))
            s = as_float_array(sigma, "sigma", ndim_min=1)
            if J.ndim != 2 or s.shape != (J.shape[1],):
                raise KinrelError(f"sigma: expected shape ({J.shape[1]},) to match sensitivity {J.shape}, got {s.shape}")
            C = J * s
        else:
            C = as_float_array(contributions, "contributions")
            if C.ndim != 2:
                raise KinrelError(f"contributions: expected shape (k, m), got {C.shape}")
        if C.shape[0] != 6:
            C6 = np.zeros((6, C.shape[1]))
            C6[: C.shape[0]] = C
            C = C6
        W = check_positive(k_sigma, "k_sigma") * np.abs(C).sum(axis=1)
        wc = _worst_case(quads, rows, m6, W)
    return AnalyticResult(
        reliability=float(R),
        failure_probability=float(F),
        error=float(err),
        method=method,
        position_reliability=float(RP),
        orientation_reliability=float(RO),
        product_approximation=float(RP * RO) if not mixed else float("nan"),
        mahalanobis_h2=float(h2),
        chi2_approximation=float(chdtr(6, h2)) if np.isfinite(h2) else 1.0,
        worst_case=wc,
        worst_case_deviation=W,
    )


def probability_batch(domain: dom.Domain, means: ArrayLike, covs: ArrayLike, *, rtol: float = 1e-9,
                      atol: float = 1e-14) -> BatchResult:
    """Analytic reliability for a batch of poses.

    Parameters
    ----------
    domain : kinrel.domains.Domain
        As for :func:`probability`.
    means : array_like, shape (..., k)
        Mean deviations, k in {6, 3, 2}.
    covs : array_like, shape (..., k, k)
        Covariances.
    rtol, atol : float
        Quadrature targets.

    Returns
    -------
    BatchResult
        Arrays of the batch shape. Poses whose active constraints (after dropping the
        negligible ones) are a single block, or a disc with one interval (the cylinder,
        e.g. the insertion domain when the +-3 deg box is negligible) are evaluated in a
        compiled parallel kernel; the others go through :func:`probability` one by one.
        The approximations of :class:`AnalyticResult` are not computed here.
    """
    m6, S6 = _embed_moments(means, covs, batch=True)
    rtol = check_positive(rtol, "rtol")
    atol = check_positive(atol, "atol")
    shape = m6.shape[:-1]
    M = np.ascontiguousarray(m6.reshape(-1, 6))
    C = np.ascontiguousarray(S6.reshape(-1, 6, 6))
    quads, rows = linearize(domain)
    nq, nr = len(quads), len(rows)
    qH = np.zeros((nq, 4, 6))
    qc = np.zeros((nq, 4))
    qA = np.zeros((nq, 4, 4))
    qk = np.zeros(nq, np.int64)
    for b, q in enumerate(quads):
        k = q.P.shape[0]
        qH[b, :k], qc[b, :k], qA[b, :k, :k], qk[b] = q.P, q.c, q.Ah, k
    rG = np.array([r.g for r in rows]).reshape(nr, 6)
    rlo = np.array([r.lo for r in rows], float)
    rhi = np.array([r.hi for r in rows], float)
    rules = []
    for d in (1, 2, 3, 4):
        rules += list(sphere_levels(d))
    xg, wg, go = gl_levels(CHORD_SIZES)
    n = M.shape[0]
    pin, pf, err = np.zeros(n), np.zeros(n), np.zeros(n)
    fast = np.zeros(n, np.bool_)
    if n:
        batch_kernel(qH, qc, qA, qk, rG, rlo, rhi, M, C, *rules, xg, wg, go, rtol, atol, pin, pf, err, fast)  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
    R = np.where(pin < 0.5, pin, 1.0 - pf)
    for i in np.nonzero(~fast)[0]:
        res = probability(domain, M[i], C[i], rtol=rtol, atol=atol)
        R[i], pf[i], err[i] = res.reliability, res.failure_probability, res.error
    return BatchResult(R.reshape(shape), pf.reshape(shape), err.reshape(shape), fast.reshape(shape))
