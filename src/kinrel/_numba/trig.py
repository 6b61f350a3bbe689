"""Numba cosine and sine of one angle: faithful (error < 1 ulp), branch-free, vectorisable.

* :func:`sincos` ``(x) -> (cos x, sin x)`` — one angle;
* :func:`sincos_lanes` ``(X, C, S)`` — C[l], S[l] = cos, sin of X[l] for every l of X, in one
  loop that LLVM vectorises (no call, no branch in it): the batched kinematics' joint angles.

Both give the same bits for the same angle (the same IEEE operations, no fast-math, no fused
multiply-add), so a pose computed one at a time or in a vectorised lane group is the same pose.

Method, for ``|x| <= BOUND`` (2^20 rad; beyond it, and for inf and NaN, the C library's
``cos``/``sin``, in both functions):

1. Reduction by pi/2 (Cody and Waite, three-part split): ``k = round(x 2/pi)`` by adding and
   subtracting 1.5 2^52; ``r = x - k P1 - k P2 - k P3 - k P3T`` with P1, P2, P3 the first three
   33-bit pieces of pi/2 (``k Pi`` exact for ``|k| < 2^20``, and ``x - k P1`` exact by Sterbenz's
   lemma) and P3T the rest rounded; the two following subtractions are error-free
   transformations (TwoSum), so r is a double-double ``rh + rl`` accurate to about 2^-150
   absolute, which covers the deepest cancellation near a multiple of pi/2 in the range.
2. On ``|r| <= pi/4``: ``sin r = r + r^3 Ps(r^2)`` and ``cos r = 1 - r^2/2 + r^4 Pc(r^2)``, Ps
   and Pc of degree 5, minimax on ``[0, (pi/4 + 1e-6)^2]`` (Remez exchange in extended precision
   against the Taylor series; errors 2^-54.8 for Ps, 2^-58.6 for Pc with the coefficients
   rounded to double), the tail rl added to first order, ``1 - r^2/2`` with its rounding error
   carried (Kahan's compensation).
3. The quadrant ``k mod 4`` (exact float arithmetic, floor) selects and negates: sin x is
   (s, c, -s, -c) and cos x (c, -s, -c, s) for quadrant 0 .. 3; ``sin(+-0) = +-0``.

The pieces of pi/2 are its binary expansion (from Machin's formula in integer arithmetic);
tests/test_trig.py derives the polynomials again and checks the error bound against an
extended-precision reference and exact rational arithmetic near multiples of pi/2.
"""
from __future__ import annotations

import math

import numpy as np

from kinrel._numba.jit import njit

__all__ = ["BOUND", "sincos", "sincos_lanes", "SIN_COEFFS", "COS_COEFFS", "PIO2_SPLIT"]

#: Largest |x| (rad) of the polynomial path; beyond it (and for inf, NaN) the C library's.
BOUND = 1048576.0  # 2^20: |k| < 2^20, so k * (a 33-bit piece) is exact

_TWO_OVER_PI = 0.6366197723675814  # 2/pi rounded
_ROUND = 6755399441055744.0  # 1.5 * 2^52: x + _ROUND - _ROUND rounds x to an integer (|x| < 2^51)
#: pi/2 = P1 + P2 + P3 + P3T: three 33-bit pieces of its binary expansion and the rest, rounded.
PIO2_SPLIT = (1.5707963267341256, 6.077100506303966e-11, 2.0222662487111665e-21, 8.4784276603689e-32)
_P1, _P2, _P3, _P3T = PIO2_SPLIT
#: (sin r - r) / r^3 ~ S1 + S2 z + ... + S6 z^5 and (cos r - 1 + z/2) / z^2 ~ C1 + ... + C6 z^5, z = r^2.
SIN_COEFFS = (-0.16666666666666666, 0.00833333333333095, -0.00019841269836760495, 2.7557316103511983e-06,
              -2.5051132032091706e-08, 1.5918141834111935e-10)
COS_COEFFS = (0.041666666666666664, -0.0013888888888887395, 2.4801587298765076e-05, -2.755731727160829e-07,
              2.087614626582519e-09, -1.1382633260861034e-11)
_S1, _S2, _S3, _S4, _S5, _S6 = SIN_COEFFS
_C1, _C2, _C3, _C4, _C5, _C6 = COS_COEFFS


@njit(cache=True)
def _reduced(x):
    """(cos x, sin x) by the polynomial path (any x; meaningful for |x| <= BOUND)."""
    k = (x * _TWO_OVER_PI + _ROUND) - _ROUND
    a = x - k * _P1  # exact
    b = k * _P2  # exact
    s1 = a - b  # TwoSum: a - b = s1 + e1 exactly
    v = s1 - a
    e1 = (a - (s1 - v)) - (b + v)
    c = k * _P3  # exact
    s2 = s1 - c  # TwoSum: s1 - c = s2 + e2 exactly
    v = s2 - s1
    e2 = (s1 - (s2 - v)) - (c + v)
    tail = (e1 + e2) - k * _P3T
    rh = s2 + tail  # Fast2Sum: r = rh + rl
    rl = tail - (rh - s2)
    z = rh * rh
    ps = _S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6))))
    pc = _C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))
    sr = rh + ((rh * z) * ps + rl * (1.0 - 0.5 * z))
    hz = 0.5 * z
    w = 1.0 - hz
    cr = w + (((1.0 - w) - hz) + (z * z * pc - rh * rl))
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0, 1, 2, 3 (exact)
    odd = (q == 1.0) | (q == 3.0)
    sv = cr if odd else sr
    cv = sr if odd else cr
    sv = -sv if q >= 2.0 else sv
    cv = -cv if (q == 1.0) | (q == 2.0) else cv
    sv = x if x == 0.0 else sv  # the sign of a zero
    return cv, sv


@njit(cache=True)
def sincos(x):
    """(cos x, sin x) of one float, error < 1 ulp (the C library's beyond :data:`BOUND`, inf, NaN)."""
    if abs(x) <= BOUND:
        return _reduced(x)
    return math.cos(x), math.sin(x)


@njit(cache=True)
def sincos_lanes(X, C, S):
    """C[l], S[l] = :func:`sincos` (X[l]) for every l of X (1-D; C and S at least as long).

    One vectorised loop of the polynomial path over all lanes, then the C library's for the
    rare lanes beyond :data:`BOUND` (or not finite), so each lane has :func:`sincos`'s bits.
    """
    n = X.shape[0]
    far = False
    for l in range(n):
        x = X[l]
        c, s = _reduced(x)
        C[l] = c
        S[l] = s
        far |= not abs(x) <= BOUND
    if far:
        for l in range(n):
            x = X[l]
            if not abs(x) <= BOUND:
                C[l] = math.cos(x)
                S[l] = math.sin(x)
