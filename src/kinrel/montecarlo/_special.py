"""Numba special functions and random numbers for the Monte Carlo kernels.

* :func:`ndtr`, :func:`ndtri` — the standard normal CDF (``0.5 erfc(-x/sqrt 2)``) and its
  inverse (Acklam's rational start, then one Halley step on the lower tail, so full double
  precision in both tails).
* :func:`law_quantile` — the marginal quantile of a law at a Gaussian copula value ``y``
  (``u = Phi(y)``; both ``Phi(y)`` and ``Phi(-y)`` are used so the upper tail keeps its
  precision): normal, uniform, truncated normal (inverse CDF), two-component normal mixture
  (safeguarded Newton/bisection on its CDF).
* A counter-based generator: the uniforms of sample ``i`` are ``mix64(state_i + n*GOLDEN)``
  with ``state_i = mix64(key + i*GOLDEN)`` (SplitMix64 finaliser), so a sample's random
  numbers depend only on (seed, i), never on chunking or thread count.
* :func:`std_normal` — Marsaglia-Tsang/Doornik ZIGNOR ziggurat (128 layers) on that stream:
  the rectangle index uses the low 7 bits and the abscissa the top 53 bits of one draw.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

# law codes
NORMAL, UNIFORM, TRUNCNORM, MIXTURE = 0, 1, 2, 3

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_MASK7 = np.uint64(127)
_TWO53 = 1.0 / 9007199254740992.0

SQRT2 = math.sqrt(2.0)
SQRT2PI = math.sqrt(2.0 * math.pi)


# ----------------------------------------------------------------------------- normal CDF
@nb.njit(cache=True, inline="always")
def ndtr(x):
    """Standard normal CDF."""
    return 0.5 * math.erfc(-x / SQRT2)


@nb.njit(cache=True, inline="always")
def npdf(x):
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
        # bracket update: g(x) = F(x) - u is increasing (for S: decreasing)
        inc = f < 0.0 if not upper else f > 0.0
        if inc:
            lo = x
        else:
            hi = x
        if f == 0.0:
            return x
        xn = x - f / fp if fp != 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-15 * (abs(x) + max(s1, s2)):
            return xn
        x = xn
        if hi - lo <= 1e-15 * (abs(x) + max(s1, s2)):
            return 0.5 * (lo + hi)
    return x


@nb.njit(cache=True)
def law_quantile(code, par, y):
    """Deviation of a law (``code``, parameters ``par``) at Gaussian copula value ``y``.

    par layout: normal (sigma); uniform (half_width); truncnorm (sigma, a, b, Phi(a), Phi(b),
    Phi(-a), Phi(-b)) with a, b in sigma units; mixture (w, m1, m2, s1, s2).
    """
    if code == NORMAL:
        return par[0] * y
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


# ----------------------------------------------------------------------------- RNG
@nb.njit(cache=True, inline="always")
def mix64(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def stream_state(key, i):
    """Initial state of sample (or direction) ``i``'s stream."""
    return mix64(key + np.uint64(i) * GOLDEN)


@nb.njit(cache=True, inline="always")
def next_u64(state):
    """(new state, 64 random bits)."""
    state = state + GOLDEN
    return state, mix64(state)


@nb.njit(cache=True, inline="always")
def u64_to_unit(x):
    """Uniform in (0, 1]: (top 53 bits + 1) * 2^-53."""
    return ((x >> _S11) + np.uint64(1)) * _TWO53


def _zig_tables(C=128, R=3.442619855899, V=9.91256303526217e-3):
    X = np.zeros(C + 1)
    f = math.exp(-0.5 * R * R)
    X[0] = V / f
    X[1] = R
    X[C] = 0.0
    for i in range(2, C):
        X[i] = math.sqrt(-2.0 * math.log(V / X[i - 1] + f))
        f = math.exp(-0.5 * X[i] * X[i])
    Rt = X[1:] / X[:-1]
    return X, Rt


ZIG_X, ZIG_R = _zig_tables()
ZIG_TAIL = 3.442619855899


@nb.njit(cache=True)
def _zig_slow(state, u, i):
    """The ziggurat's rare branches (wedges, tail), then the full loop.

    The tables are the module's (frozen into the compiled code): passing arrays to a
    function that is not inlined makes Numba reference-count them on every call site
    execution of the hot loop, which cost ~20 ns per normal.
    """
    zx = ZIG_X
    zr = ZIG_R
    while True:
        if abs(u) < zr[i]:
            return state, u * zx[i]
        if i == 0:
            # tail beyond R (Marsaglia)
            while True:
                state, b1 = next_u64(state)
                state, b2 = next_u64(state)
                x = math.log(u64_to_unit(b1)) / ZIG_TAIL
                y = math.log(u64_to_unit(b2))
                if -2.0 * y >= x * x:
                    break
            return state, (x - ZIG_TAIL) if u < 0.0 else (ZIG_TAIL - x)
        x = u * zx[i]
        f0 = math.exp(-0.5 * (zx[i] * zx[i] - x * x))
        f1 = math.exp(-0.5 * (zx[i + 1] * zx[i + 1] - x * x))
        state, b3 = next_u64(state)
        if f1 + ((b3 >> _S11) * _TWO53) * (f0 - f1) < 1.0:
            return state, x
        state, bits = next_u64(state)
        u = 2.0 * ((bits >> _S11) * _TWO53) - 1.0
        i = np.int64(bits & _MASK7)


@nb.njit(cache=True, inline="always")
def std_normal(state, zx, zr):
    """(new state, one standard normal) by the ZIGNOR ziggurat on the counter stream.

    One 64-bit draw: the top 53 bits give the abscissa, the low 7 bits the layer; the
    fast path (about 98.8 %) is inlined, wedges and tail are in :func:`_zig_slow` (which
    uses the module tables; ``zx``/``zr`` must be ``ZIG_X``/``ZIG_R``).
    """
    state, bits = next_u64(state)
    u = 2.0 * ((bits >> _S11) * _TWO53) - 1.0
    i = np.int64(bits & _MASK7)
    if abs(u) < zr[i]:
        return state, u * zx[i]
    return _zig_slow(state, u, i)


@nb.njit(cache=True, parallel=True)
def normals_block(key, start, out, zx, zr):
    """Fill ``out`` (n, k) with the standard normals of samples start..start+n-1 (tests, plots)."""
    n, k = out.shape
    for r in nb.prange(n):
        s = stream_state(key, start + r)
        for j in range(k):
            s, z = std_normal(s, zx, zr)
            out[r, j] = z


def seed_key(seed) -> tuple[np.uint64, int | None]:
    """A 64-bit stream key from a seed (int, SeedSequence or None -> fresh entropy)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = seed
    else:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            from .._validation import KinrelError

            raise KinrelError(f"seed: expected an integer or None, got {seed!r}")
        if seed is not None and int(seed) < 0:
            from .._validation import KinrelError

            raise KinrelError(f"seed: expected an integer >= 0, got {seed}")
        ss = np.random.SeedSequence(None if seed is None else int(seed))
    key = ss.generate_state(1, dtype=np.uint64)[0]
    return np.uint64(key), ss.entropy


def law_arrays(laws) -> tuple[np.ndarray, np.ndarray]:
    """Codes (k,) and parameters (k, 7) of error laws for :func:`law_quantile`."""
    from scipy.special import ndtr as sndtr

    from ..errormodel import Mixture, Normal, TruncatedNormal, Uniform

    k = len(laws)
    codes = np.zeros(k, dtype=np.int64)
    par = np.zeros((k, 7))
    for j, lw in enumerate(laws):
        if isinstance(lw, Normal):
            codes[j], par[j, 0] = NORMAL, lw.sigma
        elif isinstance(lw, Uniform):
            codes[j], par[j, 0] = UNIFORM, lw.half_width
        elif isinstance(lw, TruncatedNormal):
            a, b = lw.lower / lw.sigma, lw.upper / lw.sigma
            codes[j] = TRUNCNORM
            par[j] = [lw.sigma, a, b, sndtr(a), sndtr(b), sndtr(-a), sndtr(-b)]
        elif isinstance(lw, Mixture):
            codes[j] = MIXTURE
            par[j, :5] = [lw.weight, lw.means[0], lw.means[1], lw.sigmas[0], lw.sigmas[1]]
        else:  # pragma: no cover - ErrorModel validates its laws
            raise TypeError(lw)
    return codes, par
