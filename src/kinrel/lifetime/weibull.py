"""Weibull life distribution: censored maximum likelihood and the probability plot.

A two-parameter Weibull ``F(t) = 1 - exp(-(t/eta)**k)`` describes the ages at failure of
many independent, identical components (a lives log), or the times between failures of
one repairable system only when trend tests find no trend (see
:mod:`kinrel.lifetime.advice`). Times in hours.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import optimize, special, stats

from kinrel._core.display import estimate, field_item, parameter_frame, summary
from kinrel._core.quantiles import normal_quantile
from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_probability
from kinrel.lifetime._records import settle_record

__all__ = ["WeibullFit", "fit_weibull", "ProbabilityPlotData", "probability_plot_data", "plot_weibull"]


def _times_and_flags(times, censored, name="times"):
    t = as_float_array(times, name, ndim_min=1).reshape(-1)
    if censored is None:
        c = np.zeros(t.size, dtype=bool)
    else:
        c = np.asarray(censored, dtype=bool).reshape(-1)
        if c.size != t.size:
            raise KinrelError(f"censored: expected {t.size} flags (one per time), got {c.size}")
    if t.size == 0:
        raise KinrelError(f"{name}: expected at least one time, got none")
    if np.any(t[~c] <= 0):
        raise KinrelError(f"{name}: expected failure times > 0, got {t[~c].min():g}")
    if np.any(t < 0):
        raise KinrelError(f"{name}: expected times >= 0, got {t.min():g}")
    if not (~c).any():
        raise KinrelError(f"censored: expected at least one failure, got {t.size} censored times")
    return t, c


# ---------------------------------------------------------------------------------------
# Weibull maximum likelihood with right censoring
# ---------------------------------------------------------------------------------------


def _log_sk(k, logx):
    return special.logsumexp(k * logx)


def _profile_shape_score(k, logx, logf, r):
    """d/dk of the profile log-likelihood (divided by r); strictly decreasing in k."""
    w = np.exp(k * logx - logx.max() * k)
    return 1.0 / k + logf.mean() - np.dot(w, logx) / w.sum()


def _profile_loglik_shape(k, logx, logf, r):
    """max over eta of the scaled log-likelihood at shape k."""
    return r * math.log(k) - r * (_log_sk(k, logx) - math.log(r)) + (k - 1) * logf.sum() - r


def _loglik(k, eta, logx, logf, r):
    le = math.log(eta)
    return (r * math.log(k) - r * k * le + (k - 1) * logf.sum()
            - np.exp(k * (logx - le)).sum())


def _bracket_root(fun, x0, *, grow=2.0, lo_limit=1e-8, hi_limit=1e8, direction="both"):
    """Find [a, b] around a sign change of a decreasing function fun with fun(a) > 0 > fun(b)."""
    a = b = x0
    fa = fb = fun(x0)
    while fa <= 0:
        a /= grow
        if a < lo_limit:
            return None
        fa = fun(a)
    while fb >= 0:
        b *= grow
        if b > hi_limit:
            return None
        fb = fun(b)
    return a, b


def _brentq(fun, a, b, what):
    try:
        root, info = optimize.brentq(fun, a, b, xtol=1e-14, rtol=4 * np.finfo(float).eps,
                                     maxiter=500, full_output=True)
    except (ValueError, RuntimeError) as exc:
        raise KinrelError(f"{what}: root finding failed ({exc})") from None
    if not info.converged:
        raise KinrelError(f"{what}: root finding did not converge ({info.flag})")
    return root


def _lr_bound(profile, x_hat, target, side, what):
    """Solve profile(x) = target on one side of x_hat (multiplicative search)."""
    fun = lambda x: profile(x) - target  # noqa: E731 - > 0 near x_hat
    grow = 1.5 if side > 0 else 1 / 1.5
    x = x_hat
    for _ in range(200):
        x_next = x * grow
        if not (1e-12 < x_next / x_hat < 1e12):
            break
        if fun(x_next) < 0:
            lo, hi = sorted((x, x_next))
            return _brentq(fun, lo, hi, what)
        x = x_next
    return math.inf if side > 0 else 0.0


@summary(estimate("shape", "shape", ci="shape_ci", level="confidence", fmt="g"), estimate("scale_h", "scale", ci="scale_ci", fmt="g"),
         "n_failures", "n_censored")
@dataclass(frozen=True)
class WeibullFit:
    """Two-parameter Weibull fitted by maximum likelihood.

    ``F(t) = 1 - exp(-(t/scale)**shape)``. Intervals are two-sided at ``confidence``:
    ``*_ci`` from the observed Fisher information, taken on the log scale (always
    positive), ``*_ci_lr`` from the profile likelihood ratio (chi-square, 1 degree of
    freedom), which behaves better with few failures.

    Attributes
    ----------
    shape, scale : float
        Shape k and scale eta (hours).
    shape_ci, scale_ci : tuple of float
        Fisher-matrix intervals.
    shape_ci_lr, scale_ci_lr : tuple of float
        Likelihood-ratio intervals.
    cov : ndarray, shape (2, 2)
        Inverse observed information for (shape, scale).
    loglik : float
        Maximised log-likelihood (densities in 1/hour).
    n_failures, n_censored : int
    confidence : float
    """

    shape: float
    scale: float
    shape_ci: tuple[float, float]
    scale_ci: tuple[float, float]
    shape_ci_lr: tuple[float, float]
    scale_ci_lr: tuple[float, float]
    cov: np.ndarray
    loglik: float
    n_failures: int
    n_censored: int
    confidence: float = 0.95

    def __post_init__(self):
        settle_record(self, positive=("shape", "scale"),
                      intervals=("shape_ci", "scale_ci", "shape_ci_lr", "scale_ci_lr"))
        check_probability(self.confidence, "confidence")
        object.__setattr__(self, "cov", as_float_array(self.cov, "cov", tail=(2, 2)))

    def to_dataframe(self):
        """The two parameters as a ``pandas.DataFrame`` (needs pandas): ``parameter`` (``shape``,
        ``scale``), ``unit`` (``""``, ``"h"``), ``estimate``, ``std_error`` (from ``cov``),
        ``ci_low``/``ci_high`` (Fisher, at ``confidence``), ``ci_low_lr``/``ci_high_lr`` (likelihood ratio)."""
        return parameter_frame("WeibullFit", ("shape", "scale"), (self.shape, self.scale), units=("", "h"),
                               std_error=np.sqrt(np.diag(self.cov)), ci_low=(self.shape_ci[0], self.scale_ci[0]),
                               ci_high=(self.shape_ci[1], self.scale_ci[1]),
                               extra={"ci_low_lr": [self.shape_ci_lr[0], self.scale_ci_lr[0]],
                                      "ci_high_lr": [self.shape_ci_lr[1], self.scale_ci_lr[1]]})

    def cdf(self, t):
        """Probability of failure by t; same shape as t."""
        t = np.maximum(as_float_array(t, "t"), 0.0)
        return -np.expm1(-(t / self.scale) ** self.shape)

    def survival(self, t):
        """Reliability R(t) = 1 - F(t); same shape as t."""
        t = np.maximum(as_float_array(t, "t"), 0.0)
        return np.exp(-(t / self.scale) ** self.shape)

    def hazard(self, t):
        """Failure rate lambda(t) = (k/eta) (t/eta)**(k-1), per hour; same shape as t."""
        t = as_float_array(t, "t")
        return self.shape / self.scale * (t / self.scale) ** (self.shape - 1)

    @property
    def mean_life(self) -> float:
        """eta * Gamma(1 + 1/k): the MTTF of a component, the MTBF of a renewal process."""
        return float(self.scale * special.gamma(1.0 + 1.0 / self.shape))

    mttf = mean_life
    mtbf = mean_life

    def b_life(self, p: float = 0.10) -> float:
        """Age by which a fraction p has failed: eta * (-ln(1-p))**(1/k)."""
        p = check_probability(p, "p")
        return float(self.scale * (-math.log1p(-p)) ** (1.0 / self.shape))

    @property
    def b10(self) -> float:
        return self.b_life(0.10)


def fit_weibull(times, censored=None, *, confidence: float = 0.95) -> WeibullFit:
    """Maximum-likelihood two-parameter Weibull with right censoring.

    The shape is found from the profile score equation
    ``1/k + mean(ln t_f) - sum(x**k ln x)/sum(x**k) = 0`` (strictly decreasing in k,
    solved by bracketing and Brent's method); the scale then follows in closed form,
    ``eta**k = sum(x**k) / r``.

    Parameters
    ----------
    times : array_like, shape (n,)
        Failure and suspension times (hours), > 0 for failures.
    censored : array_like of bool, shape (n,), optional
        True where the time is a suspension (right-censored). Default: none.
    confidence : float
        Two-sided confidence level of the intervals.

    Returns
    -------
    WeibullFit

    Raises
    ------
    KinrelError
        No failures, or data for which no finite maximum exists (e.g. every failure at
        the largest time), or a solver that does not converge.
    """
    confidence = check_probability(confidence, "confidence")
    t, c = _times_and_flags(times, censored)
    fail = ~c
    pos = t > 0  # suspensions at 0 carry no information
    t, fail = t[pos], fail[pos]
    r = int(fail.sum())
    n_cens = int((~fail).sum())
    scale_ref = float(np.exp(np.log(t[fail]).mean()))
    logx = np.log(t / scale_ref)
    logf = logx[fail]
    if logf.mean() >= logx.max() - 1e-12 * max(1.0, abs(logx.max())):
        raise KinrelError(
            "times: no finite Weibull maximum-likelihood estimate: every failure is at the largest "
            f"time ({r} failure(s), {n_cens} suspension(s)); more spread-out data are needed")
    score = lambda k: _profile_shape_score(k, logx, logf, r)  # noqa: E731
    br = _bracket_root(score, 1.0, lo_limit=1e-4, hi_limit=1e4)
    if br is None:
        raise KinrelError("times: Weibull shape estimate outside [1e-4, 1e4]; the data do not "
                          "support a Weibull fit")
    k = _brentq(score, *br, "Weibull shape")
    eta_s = math.exp((_log_sk(k, logx) - math.log(r)) / k)
    ll_s = _loglik(k, eta_s, logx, logf, r)

    # observed information in scaled units
    u = logx - math.log(eta_s)
    z = np.exp(k * u)
    h_kk = -r / k**2 - np.dot(z, u * u)
    h_ee = r * k / eta_s**2 - k * (k + 1) / eta_s**2 * z.sum()
    h_ke = (-r + z.sum() + k * np.dot(z, u)) / eta_s
    info = -np.array([[h_kk, h_ke], [h_ke, h_ee]])
    try:
        cov_s = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        raise KinrelError("times: singular Fisher information at the Weibull estimate") from None
    if not np.all(np.linalg.eigvalsh(cov_s) > 0):
        raise KinrelError("times: Fisher information at the Weibull estimate is not positive definite")
    zq = normal_quantile(confidence)
    se_lk = math.sqrt(cov_s[0, 0]) / k
    se_le = math.sqrt(cov_s[1, 1]) / eta_s
    shape_ci = (k * math.exp(-zq * se_lk), k * math.exp(zq * se_lk))
    scale_ci_s = (eta_s * math.exp(-zq * se_le), eta_s * math.exp(zq * se_le))

    # likelihood-ratio intervals
    target = ll_s - stats.chi2.ppf(confidence, 1) / 2

    def prof_k(kk):
        return _profile_loglik_shape(kk, logx, logf, r)

    def k_given_eta(eta):
        le = math.log(eta)

        def s(kk):
            return r / kk - r * le + logf.sum() - np.dot(np.exp(kk * (logx - le)), logx - le)

        b = _bracket_root(s, k, lo_limit=1e-8, hi_limit=1e6)
        if b is None:
            raise KinrelError("Weibull likelihood-ratio interval: shape profile did not bracket")
        return _brentq(s, *b, "Weibull profile shape")

    def prof_eta(eta):
        return _loglik(k_given_eta(eta), eta, logx, logf, r)

    shape_ci_lr = (_lr_bound(prof_k, k, target, -1, "Weibull shape interval"),
                   _lr_bound(prof_k, k, target, +1, "Weibull shape interval"))
    scale_ci_lr_s = (_lr_bound(prof_eta, eta_s, target, -1, "Weibull scale interval"),
                     _lr_bound(prof_eta, eta_s, target, +1, "Weibull scale interval"))

    jac = np.diag([1.0, scale_ref])
    return WeibullFit(
        shape=k,
        scale=eta_s * scale_ref,
        shape_ci=shape_ci,
        scale_ci=tuple(v * scale_ref for v in scale_ci_s),
        shape_ci_lr=shape_ci_lr,
        scale_ci_lr=tuple(v * scale_ref for v in scale_ci_lr_s),
        cov=jac @ cov_s @ jac,
        loglik=float(ll_s - r * math.log(scale_ref)),
        n_failures=r,
        n_censored=n_cens,
        confidence=confidence,
    )


# ---------------------------------------------------------------------------------------
# Probability plot
# ---------------------------------------------------------------------------------------

RankMethod = Literal["bernard", "exact"]


def _bernard(adj, n):
    return (adj - 0.3) / (n + 0.4)


def _exact_median_rank(adj, n):
    return stats.beta.ppf(0.5, adj, n - adj + 1.0)


_RANK_METHODS = {"bernard": _bernard, "exact": _exact_median_rank}


@summary(field_item(lambda d: d.times.size, "points"), "line_shape", "line_scale")
@dataclass(frozen=True)
class ProbabilityPlotData:
    """Weibull probability-plot coordinates.

    Attributes
    ----------
    times : ndarray, shape (r,)
        Failure times, sorted.
    adjusted_rank : ndarray, shape (r,)
        Johnson's adjusted ranks (the plain ranks 1..r without censoring).
    probability : ndarray, shape (r,)
        Median-rank plotting positions F_i.
    x, y : ndarray, shape (r,)
        ``ln t`` and ``ln(-ln(1 - F))``; a Weibull plots as the line ``y = k x - k ln eta``.
    line_x, line_y : ndarray, shape (m,)
        The fitted line over the range of the data (``fit`` given, else rank regression
        of x on y).
    line_shape, line_scale : float
        Parameters of that line.
    """

    times: np.ndarray
    adjusted_rank: np.ndarray
    probability: np.ndarray
    x: np.ndarray
    y: np.ndarray
    line_x: np.ndarray
    line_y: np.ndarray
    line_shape: float
    line_scale: float


def probability_plot_data(
    times,
    censored=None,
    *,
    method: RankMethod = "bernard",
    fit: WeibullFit | None = None,
    n_line: int = 50,
) -> ProbabilityPlotData:
    """Median-rank plotting positions for a Weibull plot, with Johnson's adjusted ranks.

    Times are sorted (failures before suspensions at equal times); for the i-th item
    (1-based) of n, a failure's adjusted rank is
    ``j_prev + (n + 1 - j_prev) / (1 + n - i + 1)`` (Johnson's increment, with
    ``n - i + 1`` the reverse rank). ``method="bernard"`` gives ``F = (j - 0.3)/(n + 0.4)``;
    ``"exact"`` the median of Beta(j, n - j + 1).

    Parameters
    ----------
    times : array_like, shape (n,)
    censored : array_like of bool, shape (n,), optional
    method : {"bernard", "exact"}
    fit : WeibullFit, optional
        Draw this fit's line; otherwise rank regression (x on y) of the points.
    n_line : int
        Points on the line.

    Returns
    -------
    ProbabilityPlotData
    """
    rank_fun = check_choice(method, "method", _RANK_METHODS)
    t, c = _times_and_flags(times, censored)
    order = np.lexsort((c, t))  # by time, failures first at ties
    t, c = t[order], c[order]
    n = t.size
    adj, prev = [], 0.0
    for i in range(n):
        if not c[i]:
            prev = prev + (n + 1 - prev) / (1 + (n - i))
            adj.append(prev)
    adj = np.array(adj)
    tf = t[~c]
    prob = rank_fun(adj, n)
    x, y = np.log(tf), np.log(-np.log1p(-prob))
    if fit is not None:
        k, eta = fit.shape, fit.scale
    else:
        if tf.size < 2 or np.ptp(y) == 0:
            raise KinrelError("times: rank regression needs at least two distinct failures")
        slope, icpt = np.polyfit(y, x, 1)  # x = ln eta + y / k
        k, eta = 1.0 / slope, math.exp(icpt)
    lx = np.linspace(x.min(), x.max(), int(n_line)) if x.size > 1 else x.copy()
    ly = k * (lx - math.log(eta))
    return ProbabilityPlotData(tf, adj, prob, x, y, lx, ly, float(k), float(eta))


def plot_weibull(ax, data: ProbabilityPlotData, *, label: str | None = None):
    """Draw a :class:`ProbabilityPlotData` on a matplotlib Axes (Weibull paper axes)."""
    ax.plot(data.x, data.y, "o", label=label or "failures (median ranks)")
    ax.plot(data.line_x, data.line_y, "-",
            label=f"k = {data.line_shape:.3g}, eta = {data.line_scale:.4g} h")
    ax.set_xlabel("ln t  (t in hours)")
    ax.set_ylabel("ln(-ln(1 - F))")
    ax.legend()
    return ax

