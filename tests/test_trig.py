"""kinrel._numba.trig against independent references: the C library's sinl/cosl in x87 extended
precision (np.longdouble, 64-bit significand: 11 bits beyond double), exact rational arithmetic
(pi from Machin's formula in integers) near multiples of pi/2, Taylor series for the polynomials.

Stated bound: every result is within 1 ulp of the exact value (faithful: one of the two doubles
around it); the tests assert < 1 ulp (the measured maximum is about 0.87 ulp).
"""
from fractions import Fraction
from math import factorial

import numpy as np
import pytest

from kinrel._numba import trig

LD = np.longdouble
pytestmark = pytest.mark.skipif(np.finfo(LD).nmant < 63, reason="needs x87 extended long double for the reference")


def _pi_fixed(bits):
    """floor(pi 2^bits) up to one unit: Machin's pi = 16 atan(1/5) - 4 atan(1/239), integers only."""
    g = bits + 16
    one = 1 << g

    def atan_inv(n):
        s, t, k, sign = 0, one // n, 1, 1
        while t:
            s += sign * (t // k)
            t //= n * n
            k += 2
            sign = -sign
        return s

    return (16 * atan_inv(5) - 4 * atan_inv(239)) >> 16


PI = Fraction(_pi_fixed(400), 1 << 400)  # |PI - pi| < 2^-395


def lanes(x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    C, S = np.empty_like(x), np.empty_like(x)
    trig.sincos_lanes(x, C, S)
    return C, S


def ulp_error(got, ref):
    """|got - ref| in units of the last place of the double nearest ref (ref in long double)."""
    u = np.spacing(np.abs(ref.astype(np.float64))).astype(LD)
    return np.abs((got.astype(LD) - ref) / u)


def test_split_of_pi_over_2():
    p = [Fraction(v) for v in trig.PIO2_SPLIT]
    assert abs(sum(p) - PI / 2) < Fraction(1, 2 ** 155)
    for v in trig.PIO2_SPLIT[:3]:  # 33 significant bits: k * piece is exact for |k| < 2^20
        m, e = np.frexp(v)
        assert float(m * 2 ** 33) == int(m * 2 ** 33)
    assert trig.BOUND * 2 / np.pi < 2 ** 20


def test_polynomials_against_taylor_series():
    """(sin r - r)/r^3 and (cos r - 1 + r^2/2)/r^4 by their Taylor series on |r| <= pi/4 + 1e-6."""
    z = np.linspace(LD(0), LD((np.pi / 4 + 1e-6) ** 2), 20001, dtype=LD)
    g = sum((-1) ** n * z ** (n - 1) / LD(factorial(2 * n + 1)) for n in range(1, 25))
    h = sum((-1) ** n * z ** (n - 2) / LD(factorial(2 * n)) for n in range(2, 25))
    ps = np.polyval(np.array(trig.SIN_COEFFS[::-1], dtype=LD), z)
    pc = np.polyval(np.array(trig.COS_COEFFS[::-1], dtype=LD), z)
    assert np.max(np.abs(g - ps)) < 2.0 ** -54.5
    assert np.max(np.abs(h - pc)) < 2.0 ** -58


@pytest.mark.parametrize("half_width", [np.pi / 4, 7.0, 100.0, trig.BOUND])
def test_faithful_against_extended_precision(half_width):
    x = np.random.default_rng(5).uniform(-half_width, half_width, 1_500_000)
    C, S = lanes(x)
    xl = x.astype(LD)
    assert np.max(ulp_error(C, np.cos(xl))) < 1.0
    assert np.max(ulp_error(S, np.sin(xl))) < 1.0
    assert np.max(np.abs(C * C + S * S - 1.0)) < 4 * np.finfo(float).eps


def _exact_sincos(x):
    """cos x, sin x of a double near a multiple of pi/2 by exact rational reduction (as long double)."""
    X = Fraction(x)
    k = round(X / (PI / 2))
    r = X - k * PI / 2
    assert abs(r) < Fraction(1, 1000)
    s = sum(Fraction((-1) ** n) * r ** (2 * n + 1) / factorial(2 * n + 1) for n in range(6))
    c = sum(Fraction((-1) ** n) * r ** (2 * n) / factorial(2 * n) for n in range(6))
    cs, sn = [(c, s), (-s, c), (-c, -s), (s, -c)][k % 4]

    def ld(f):  # a rational to long double, to 2^-128 relative
        e = max(f.numerator.bit_length() - f.denominator.bit_length(), -1100)
        m = round(f * Fraction(2) ** (128 - e))
        return LD(m) * LD(2) ** (e - 128) if m else LD(0)

    return ld(cs), ld(sn)


def test_near_multiples_of_pi_over_2_exactly():
    """The deepest cancellations of the reduction: for every k up to BOUND 2/pi, the double nearest
    k pi/2 (long double estimate), the 40 closest relative to their ulp and a spread of others,
    with their neighbours; against exact rational arithmetic."""
    k = np.arange(1, int(trig.BOUND * 2 / np.pi), dtype=np.int64)
    t = k.astype(LD) * (LD(np.pi) / 2 + (LD(float(PI / 2 - Fraction(float(PI / 2))))))  # pi/2 to ~2^-64 relative
    x = t.astype(np.float64)
    miss = np.abs((x.astype(LD) - t) / np.spacing(x).astype(LD))
    pick = np.unique(np.concatenate([np.argsort(miss)[:40], np.arange(0, k.size, k.size // 60), np.arange(8)]))
    xs = np.concatenate([np.nextafter(x[pick], -np.inf), x[pick], np.nextafter(x[pick], np.inf)])
    xs = np.concatenate([xs, -xs])
    C, S = lanes(xs)
    ref = np.array([_exact_sincos(v) for v in xs], dtype=LD)
    assert np.max(ulp_error(C, ref[:, 0])) < 1.0
    assert np.max(ulp_error(S, ref[:, 1])) < 1.0
    # the reference sinl/cosl agree with the exact values there too (they are the reference elsewhere)
    assert np.max(ulp_error(np.sin(xs.astype(LD)).astype(np.float64), ref[:, 1])) < 0.51


def test_special_values():
    tiny = np.array([0.0, 5e-324, 1e-310, 2.0 ** -1022, 1e-200, 1e-20, 2.0 ** -28])
    C, S = lanes(np.concatenate([tiny, -tiny]))
    assert np.array_equal(S, np.concatenate([tiny, -tiny]))  # sin x = x (and the sign of a zero)
    assert np.array_equal(np.signbit(S), np.signbit(np.concatenate([tiny, -tiny])))
    assert np.all(C == 1.0)
    C, S = lanes([np.inf, -np.inf, np.nan])
    assert np.all(np.isnan(C)) and np.all(np.isnan(S))
    far = np.array([np.nextafter(trig.BOUND, np.inf), -2.0 ** 21, 1e22, 1e300, np.finfo(float).max])
    C, S = lanes(far)  # the C library's
    assert np.array_equal(C, np.cos(far)) and np.array_equal(S, np.sin(far))
    quarter = np.arange(-64, 65) * (np.pi / 4)
    C, S = lanes(quarter)
    xl = quarter.astype(LD)
    assert np.max(ulp_error(C, np.cos(xl))) < 1.0 and np.max(ulp_error(S, np.sin(xl))) < 1.0
    edge = np.array([trig.BOUND, -trig.BOUND, np.nextafter(trig.BOUND, 0)])
    C, S = lanes(edge)
    assert np.max(ulp_error(C, np.cos(edge.astype(LD)))) < 1.0 and np.max(ulp_error(S, np.sin(edge.astype(LD)))) < 1.0


def test_symmetry_and_scalar_equals_lanes():
    rng = np.random.default_rng(6)
    x = np.concatenate([rng.uniform(-10, 10, 20000), rng.uniform(-trig.BOUND, trig.BOUND, 2000),
                        [0.0, -0.0, 1e-300, 3e6, -1e20, np.inf, np.nan], np.arange(-20, 21) * (np.pi / 2)])
    C, S = lanes(x)
    Cm, Sm = lanes(-x)
    ok = np.isfinite(x) & (np.abs(x) <= trig.BOUND)
    assert np.array_equal(Cm[ok], C[ok]) and np.array_equal(Sm[ok], -S[ok])  # cos even, sin odd, bit for bit
    scalar = np.array([trig.sincos(v) for v in x])
    assert np.array_equal(scalar[:, 0], C, equal_nan=True) and np.array_equal(scalar[:, 1], S, equal_nan=True)
    for n in (1, 3, 7, 64, 65):  # any length, far lanes mixed in: each lane has the scalar's bits
        y = x[-n:].copy()
        Cy, Sy = lanes(y)
        assert np.array_equal(Cy, C[-n:], equal_nan=True) and np.array_equal(Sy, S[-n:], equal_nan=True)
