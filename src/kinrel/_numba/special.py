"""Numba special functions: the standard normal CDF, its inverse and error-law quantiles.

* :func:`ndtr`, :func:`ndtrc`, :func:`npdf`, :func:`ndtri` — the standard normal CDF
  (``0.5 erfc(-x/sqrt 2)``), its complement ``1 - ndtr(x)`` computed directly
  (``0.5 erfc(x/sqrt 2)``, full relative precision in the upper tail), the density, and the
  inverse CDF (Acklam's rational start, then one Halley step on the lower tail, with
  ``1 - p`` for ``p > 0.5``, so full double precision in both tails). The one copy used by
  the analytic and Monte Carlo kernels.
* :func:`law_quantile` — the marginal quantile of a law at a Gaussian copula value ``y``
  (``u = Phi(y)``; both ``Phi(y)`` and ``Phi(-y)`` are used so the upper tail keeps its
  precision): normal, uniform, truncated normal (inverse CDF), two-component normal mixture
  (safeguarded Newton/bisection on its CDF), generalised normal (``|x / s|^shape`` is a
  Gamma(1/shape) variable: safeguarded Newton on the regularised incomplete gamma function,
  series below ``a + 1``, Lentz's continued fraction above).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

# law codes
NORMAL, UNIFORM, TRUNCNORM, MIXTURE, GENNORM = 0, 1, 2, 3, 4

SQRT2 = math.sqrt(2.0)
SQRT2PI = math.sqrt(2.0 * math.pi)

# ----------------------------------------------------------------------------- normal CDF
@nb.njit(cache=True, inline="always")
def ndtr(x):
    """Standard normal CDF."""
    return 0.5 * math.erfc(-x / SQRT2)


@nb.njit(cache=True, inline="always")
def ndtrc(x):
    """Standard normal survival function ``1 - ndtr(x)``, computed directly."""
    return 0.5 * math.erfc(x / SQRT2)


@nb.njit(cache=True, inline="always")
def npdf(x):
    """Standard normal density."""
    return math.exp(-0.5 * x * x) / SQRT2PI


@nb.njit(cache=True)
def _ndtri_lower(p):
    """Inverse normal CDF for 0 < p <= 0.5 (Acklam start + one Halley step)."""
    if p <= 0.0:
        return -np.inf
    if p < 0.02425:
        q = math.sqrt(-2.0 * math.log(p))
        x = (((((-7.784894002430293e-03 * q - 3.223964580411365e-01) * q - 2.400758277161838e00) * q
               - 2.549732539343734e00) * q + 4.374664141464968e00) * q + 2.938163982698783e00) / (
            (((7.784695709041462e-03 * q + 3.224671290700398e-01) * q + 2.445134137142996e00) * q
             + 3.754408661907416e00) * q + 1.0)
    else:
        q = p - 0.5
        r = q * q
        x = (((((-3.969683028665376e01 * r + 2.209460984245205e02) * r - 2.759285104469687e02) * r
               + 1.383577518672690e02) * r - 3.066479806614716e01) * r + 2.506628277459239e00) * q / (
            ((((-5.447609879822406e01 * r + 1.615858368580409e02) * r - 1.556989798598866e02) * r
              + 6.680131188771972e01) * r - 1.328068155288572e01) * r + 1.0)
    # Halley refinement on Phi(x) - p (Phi accurate in the lower tail)
    e = ndtr(x) - p
    u = e * SQRT2PI * math.exp(0.5 * x * x)
    x = x - u / (1.0 + 0.5 * x * u)
    return x


@nb.njit(cache=True)
def ndtri(p):
    """Inverse standard normal CDF, full precision in both tails (1 - p is exact for p >= 0.5)."""
    if p >= 1.0:
        return np.inf
    if p > 0.5:
        return -_ndtri_lower(1.0 - p)
    return _ndtri_lower(p)


# ----------------------------------------------------------------------------- laws
@nb.njit(cache=True, inline="always")
def _safeguarded_newton(x, f, fp, lo, hi, root_above):
    """One step of a bracketed Newton search for a root of f: the bracket [lo, hi] shrunk to the
    side of x the root lies on (``root_above``: above x), then the Newton step from x, or the
    bisection of the bracket when that step is undefined or leaves it. Returns (x_next, lo, hi)."""
    if root_above:
        lo = x
    else:
        hi = x
    xn = x - f / fp if fp != 0.0 else 0.5 * (lo + hi)
    if not (lo < xn < hi):
        xn = 0.5 * (lo + hi)
    return xn, lo, hi


@nb.njit(cache=True)
def _mixture_quantile(w, m1, m2, s1, s2, u, uc):
    """Quantile of w N(m1, s1^2) + (1-w) N(m2, s2^2) at probability u (uc = 1 - u)."""
    upper = u > 0.5
    target = uc if upper else u
    lo = min(m1, m2) - 40.0 * max(s1, s2)
    hi = max(m1, m2) + 40.0 * max(s1, s2)
    mean = w * m1 + (1.0 - w) * m2
    var = w * (s1 * s1 + m1 * m1) + (1.0 - w) * (s2 * s2 + m2 * m2) - mean * mean
    x = mean + math.sqrt(max(var, 1e-300)) * (-ndtri(uc) if upper else ndtri(u))
    if not (lo < x < hi):
        x = 0.5 * (lo + hi)
    for _ in range(200):
        if upper:  # survival S(x) = target, S decreasing
            f = w * ndtr(-(x - m1) / s1) + (1.0 - w) * ndtr(-(x - m2) / s2) - target
            fp = -(w * npdf((x - m1) / s1) / s1 + (1.0 - w) * npdf((x - m2) / s2) / s2)
        else:
            f = w * ndtr((x - m1) / s1) + (1.0 - w) * ndtr((x - m2) / s2) - target
            fp = w * npdf((x - m1) / s1) / s1 + (1.0 - w) * npdf((x - m2) / s2) / s2
        if f == 0.0:
            return x
        # g(x) = F(x) - u is increasing (for S: decreasing)
        xn, lo, hi = _safeguarded_newton(x, f, fp, lo, hi, f < 0.0 if not upper else f > 0.0)
        if abs(xn - x) <= 1e-15 * (abs(x) + max(s1, s2)):
            return xn
        x = xn
        if hi - lo <= 1e-15 * (abs(x) + max(s1, s2)):
            return 0.5 * (lo + hi)
    return x


@nb.njit(cache=True)
def _gamma_pq(a, s, lga):
    """(P(a, x), Q(a, x)) at ``x = exp(s)``, the regularised incomplete gamma functions (``lga = lgamma(a)``).

    Given the logarithm so that tiny x (x^a not representable as x) keep their precision.
    """
    x = math.exp(s)
    lead = math.exp(a * s - x - lga)
    if x < a + 1.0:  # series for P
        term = 1.0 / a
        tot = term
        n = a
        for _ in range(1000):
            n += 1.0
            term *= x / n
            tot += term
            if abs(term) < abs(tot) * 1e-17:
                break
        p = tot * lead
        return p, 1.0 - p
    # continued fraction for Q (modified Lentz)
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    for i in range(1, 1000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < tiny:
            d = tiny
        c = b + an / c
        if abs(c) < tiny:
            c = tiny
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    q = lead * h
    return 1.0 - q, q


@nb.njit(cache=True)
def _gamma_log_quantile(a, lga, target, upper):
    """log t with Q(a, t) = target (``upper``) or P(a, t) = target, by safeguarded Newton on log t."""
    if target <= 0.0:
        return np.inf if upper else -np.inf
    lo = -1e6
    hi = math.log(a + 60.0 + 60.0 * math.sqrt(a) + 1e3)
    # start: the lower-tail power law P ~ t^a / Gamma(a + 1), or the mean
    if not upper and target < 0.5:
        s = (math.log(target) + math.lgamma(a + 1.0)) / a
    else:
        s = math.log(a)
    if not (lo < s < hi):
        s = 0.5 * (lo + hi)
    for _ in range(300):
        p, q = _gamma_pq(a, s, lga)
        f = (q - target) if upper else (p - target)
        dens = math.exp(a * s - math.exp(s) - lga)  # d/ds of P (of Q: its negative)
        fp = -dens if upper else dens
        if f == 0.0:
            return s
        sn, lo, hi = _safeguarded_newton(s, f, fp, lo, hi, (f < 0.0) != upper)
        if abs(sn - s) <= 1e-15 * max(1.0, abs(s)):
            return sn
        s = sn
        if hi - lo <= 1e-15 * max(1.0, abs(s)):
            break
    return s


@nb.njit(cache=True)
def gennorm_quantile(scale, shape, lga, y):
    """Generalised normal deviation at Gaussian copula value ``y`` (``lga = lgamma(1 / shape)``)."""
    a = 1.0 / shape
    ay = abs(y)
    tail = 2.0 * ndtrc(ay)  # P(|x| > t), accurate in the tail
    upper = tail < 0.5
    # else P(|x| <= t) = 1 - tail, accurate near 0; one call with a run-time flag: a literal
    # True / False would compile _gamma_log_quantile twice
    s = _gamma_log_quantile(a, lga, tail if upper else math.erf(ay / SQRT2), upper)
    x = scale * math.exp(a * s)  # |x / scale|^shape = t
    return x if y >= 0.0 else -x


@nb.njit(cache=True)
def law_quantile(code, par, y):
    """Deviation of a law (``code``, parameters ``par``) at Gaussian copula value ``y``.

    par layout: normal (sigma); uniform (half_width); truncnorm (sigma, a, b, Phi(a), Phi(b),
    Phi(-a), Phi(-b)) with a, b in sigma units; mixture (w, m1, m2, s1, s2); generalised normal
    (scale, shape, lgamma(1 / shape)).
    """
    if code == NORMAL:
        return par[0] * y
    if code == GENNORM:
        return gennorm_quantile(par[0], par[1], par[2], y)
    u = ndtr(y)
    uc = ndtr(-y)
    if code == UNIFORM:
        if u <= 0.5:
            return par[0] * (2.0 * u - 1.0)
        return par[0] * (1.0 - 2.0 * uc)
    if code == TRUNCNORM:
        a = par[1]
        b = par[2]
        if u <= 0.5 and a < 0.0:
            F = uc * par[3] + u * par[4]
            x = ndtri(F)
        else:
            S = uc * par[5] + u * par[6]
            x = -ndtri(S)
        if x < a:
            x = a
        if x > b:
            x = b
        return par[0] * x
    return _mixture_quantile(par[0], par[1], par[2], par[3], par[4], u, uc)
