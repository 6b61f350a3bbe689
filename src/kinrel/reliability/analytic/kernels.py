"""Numba kernels: Gaussian probabilities of quadratic and interval regions.

Every kernel works in whitened coordinates (independent standard normal variables) and
returns the inside probability and the outside (failure) probability computed
*directly*, so that tiny failure probabilities keep their relative accuracy instead of
being ``1 - (something close to 1)``. The normal CDF, its complement and inverse are the
one copy of :mod:`kinrel._numba.special`. The quadrature rules the kernels take come from
:mod:`kinrel.reliability.analytic.rules`; the engine that chooses a kernel is
:mod:`kinrel.reliability.analytic.engine`.

* :func:`gchi2_rule`, :func:`gchi2_adapt` — one quadratic block (generalised chi-square)
  by a polar decomposition with a closed-form radial part;
* :func:`chord_rule`, :func:`chord_levels` — a disc with one correlated interval row;
* :func:`seq_gl`, :func:`seq_qmc` — sequential conditioning over levels (below);
* :func:`batch_kernel` — many poses at once (the fast path of ``probability_batch``).

Level representation (sequential conditioning)
----------------------------------------------
Variables ``v_0 .. v_{n-1}`` are iid N(0, 1). A level ``i`` may belong to a quadratic
block ``b = qblk[i]`` (``isq[i] = 1``): the block's constraint is
``sum_{j in b} qlam[j] (v_j + delta_j)^2 <= qt[b]`` with ``delta_j = qd0[j] + qG[j, :j] . v[:j]``.
Interval rows ``r`` read ``rlo[r] <= rC[r, :] . v <= rhi[r]`` and act on their last
non-zero variable ``rlast[r]``. At level ``i`` the admissible interval of ``v_i`` given
``v_<i`` is the intersection of the row limits and of the projection of the block's
remaining ellipsoid; the innermost level is integrated in closed form.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from kinrel._numba.special import SQRT2PI, ndtr, ndtrc, ndtri, npdf

WINDOW = 8.5  # |z| beyond this carries < 2e-17 of mass; clipped in quadrature levels
RANK_TOL = 1e-12  # eigenvalues below this fraction of the largest are treated as zero
ABS_TOL = 1e-30  # dimensionless variances (sigma / domain size)^2 below this are zero
DROP_RTOL = 1e-9  # negligible constraints: dropped total <= this * (largest marginal failure)

@numba.njit(cache=True)
def pdiff(a, b):
    """ndtr(b) - ndtr(a) without cancellation in either tail (0 if b <= a)."""
    if b <= a:
        return 0.0
    if a >= 0.0:
        return ndtrc(a) - ndtrc(b)
    if b <= 0.0:
        return ndtr(b) - ndtr(a)
    return 1.0 - ndtr(a) - ndtrc(b)


@numba.njit(cache=True)
def pout(a, b):
    """ndtr(a) + ndtrc(b): the mass outside [a, b] (1 if b <= a)."""
    if b <= a:
        return 1.0
    return ndtr(a) + ndtrc(b)




# ----------------------------------------------------------------------------- Mahalanobis distance
@numba.njit(cache=True, inline="always")
def _h2_g(lam, d2, mu, two):
    """sum_j lam_j d2_j / (1 + mu lam_j)^two in order (two = 2.0, passed in: ``x ** two`` is the
    C pow that Python's float power calls, which a literal 2.0 would turn into x * x)."""
    s = 0.0
    for j in range(lam.shape[0]):
        s += lam[j] * d2[j] / (1.0 + mu * lam[j]) ** two
    return s


@numba.njit(cache=True)
def quad_h2(lam, delta, t, two):
    """Squared Mahalanobis distance from the mean (w = 0) to the boundary of the whitened
    ellipsoid ``sum_j lam_j (w_j + delta_j)^2 <= t`` (0 if the mean is inside; ``two`` = 2.0).

    The nearest point is ``w_j = -delta_j mu lam_j / (1 + mu lam_j)`` with the Lagrange
    multiplier mu in (-1/lam_max, 0) found by 64 bisection steps, or lies along the
    largest-lambda axis (degenerate case). Sums run in index order.
    """
    n = lam.shape[0]
    if n == 0:
        return np.inf if t >= 0 else 0.0
    s = 0.0
    for j in range(n):
        s += lam[j] * (delta[j] * delta[j])
    if s >= t:
        return 0.0
    lmax = lam[0]
    for j in range(1, n):
        if lam[j] > lmax:
            lmax = lam[j]
    thr = lmax * (1 - 1e-12)
    lo_mu = -1.0 / lmax
    eps = 1e-15 / lmax
    d2 = np.empty(n)
    on_axis = True  # delta vanishes on the largest-lambda axis
    for j in range(n):
        d2[j] = delta[j] * delta[j]
        if lam[j] >= thr and delta[j] != 0:
            on_axis = False
    if on_axis or _h2_g(lam, d2, lo_mu + eps, two) < t:
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for j in range(n):
            if lam[j] >= thr:
                s3 += d2[j]
            else:
                v = delta[j] / (1 - lam[j] / lmax)
                s1 += lam[j] * (v * v)
                dv = v - delta[j]
                s2 += dv * dv
        rem = t - s1
        rem = 0.0 if 0.0 > rem else rem  # Python's max(rem, 0.0)
        return s2 + rem / lmax + s3
    a = lo_mu + eps
    b = 0.0
    for _ in range(64):
        c = 0.5 * (a + b)
        if _h2_g(lam, d2, c, two) > t:
            a = c
        else:
            b = c
    h = 0.5 * (a + b)
    s = 0.0
    for j in range(n):
        dv = delta[j] / (1 + h * lam[j]) - delta[j]
        s += dv * dv
    return s


# ----------------------------------------------------------------------------- chi-square radial
@numba.njit(cache=True)
def _lower_gamma_series(s, y):
    # regularised lower incomplete gamma P(s, y) by its series (y small)
    term = 1.0 / s
    total = term
    for k in range(1, 200):
        term *= y / (s + k)
        total += term
        if term < 1e-17 * total:
            break
    return total * math.exp(s * math.log(y) - y - math.lgamma(s))


@numba.njit(cache=True)
def chi2_cdf_sf(d, x):
    """(F, 1 - F) of chi-square with d in {1, 2, 3, 4} degrees of freedom at x, both direct."""
    if x <= 0.0:
        return 0.0, 1.0
    y = 0.5 * x
    if d == 1:
        return math.erf(math.sqrt(y)), math.erfc(math.sqrt(y))
    if d == 2:
        return -math.expm1(-y), math.exp(-y)
    if d == 3:
        q = math.erfc(math.sqrt(y)) + 2.0 * math.sqrt(y / math.pi) * math.exp(-y)
    else:
        q = math.exp(-y) * (1.0 + y)
    if y < 1.0:
        p = _lower_gamma_series(0.5 * d, y)
        return p, 1.0 - p if p > 0.5 else q
    return 1.0 - q, q


@numba.njit(cache=True)
def _radial(d, beta, a, b):
    """int_a^b (u + beta)^(d-1) exp(-u^2/2) du for d in 1..4, b may be +inf."""
    ea = math.exp(-0.5 * a * a)
    if b == np.inf:
        eb = 0.0
        D0 = SQRT2PI * ndtrc(a)
        bb = 0.0
    else:
        eb = math.exp(-0.5 * b * b)
        D0 = SQRT2PI * pdiff(a, b)
        bb = b
    if d == 1:
        return D0
    D1 = ea - eb
    if d == 2:
        return D1 + beta * D0
    D2 = a * ea - bb * eb + D0
    if d == 3:
        return D2 + 2.0 * beta * D1 + beta * beta * D0
    D3 = a * a * ea - bb * bb * eb + 2.0 * D1
    return D3 + 3.0 * beta * D2 + 3.0 * beta * beta * D1 + beta**3 * D0


@numba.njit(cache=True, inline="always")
def _along(lam, delta, dirs, k, weighted):
    """``(s' diag(lam) s, s' diag(lam) delta)`` of direction ``s = dirs[k]`` (``s' delta`` unless ``weighted``)."""
    A = 0.0
    B = 0.0
    for j in range(lam.shape[0]):
        s = dirs[k, j]
        A += lam[j] * s * s
        B += (lam[j] * s if weighted else s) * delta[j]
    return A, B


@numba.njit(cache=True)
def gchi2_rule(lam, delta, t, dirs, wts):
    """P(sum lam_j (w_j + delta_j)^2 <= t), w ~ N(0, I_d), on one sphere rule.

    The mean inside the ellipsoid: polar coordinates about the mean, the radial part is a
    chi-square CDF/SF in closed form. Otherwise polar about the ellipsoid centre, the
    radial part is a closed-form Gaussian moment integral. Returns (inside, outside).
    """
    d = lam.shape[0]
    if t <= 0.0:
        return 0.0, 1.0
    q = 0.0
    for j in range(d):
        q += lam[j] * delta[j] * delta[j]
    surf = 0.0
    for k in range(wts.shape[0]):
        surf += wts[k]
    pin = 0.0
    pout_ = 0.0
    if q < t:
        for k in range(wts.shape[0]):
            A, B = _along(lam, delta, dirs, k, True)
            disc = math.sqrt(B * B + A * (t - q))
            rho = (t - q) / (B + disc) if B >= 0.0 else (disc - B) / A
            F, S = chi2_cdf_sf(d, rho * rho)
            pin += wts[k] * F
            pout_ += wts[k] * S
        return pin / surf, pout_ / surf
    dd = 0.0
    for j in range(d):
        dd += delta[j] * delta[j]
    for k in range(wts.shape[0]):
        A, beta = _along(lam, delta, dirs, k, False)
        rmax = math.sqrt(t / A)
        kap = max(dd - beta * beta, 0.0)
        ek = math.exp(-0.5 * kap)
        if ek == 0.0:
            continue
        pin += wts[k] * ek * _radial(d, beta, -beta, rmax - beta)
        pout_ += wts[k] * ek * _radial(d, beta, rmax - beta, np.inf)
    c = (2.0 * math.pi) ** (-0.5 * d)
    return pin * c, pout_ * c


@numba.njit(cache=True, inline="always")
def _refined(in0, out0, in1, out1, rtol, atol):
    """(change, converged) between two refinement levels: the larger change of the inside and
    outside probabilities, against ``max(atol, rtol * min(inside, outside))``."""
    err = max(abs(in1 - in0), abs(out1 - out0))
    return err, err <= max(atol, rtol * min(in1, out1))


@numba.njit(cache=True)
def gchi2_adapt(lam, delta, t, dirs_all, wts_all, offs, rtol, atol):
    """Adaptive :func:`gchi2_rule` over nested-size rules; returns (inside, outside, err)."""
    nlev = offs.shape[0] - 1
    i0, o0 = gchi2_rule(lam, delta, t, dirs_all[offs[0]:offs[1]], wts_all[offs[0]:offs[1]])
    if nlev == 1:
        return i0, o0, 1e-16 * max(i0, o0)
    err = 0.0
    for lev in range(1, nlev):
        i1, o1 = gchi2_rule(lam, delta, t, dirs_all[offs[lev]:offs[lev + 1]], wts_all[offs[lev]:offs[lev + 1]])
        err, done = _refined(i0, o0, i1, o1, rtol, atol)
        i0, o0 = i1, o1
        if done:
            break
    return i0, o0, err


# ----------------------------------------------------------------------------- chord (disc x 1 row)
@numba.njit(cache=True)
def chord_rule(B11, B12, B22, b1, b2, gam, g, cz, off, lo, hi, xg, wg):
    """Disc ``w'B w + 2 b.w + gam <= 0`` in whitened (w1, w2) with one interval row.

    The row is ``lo <= off + g w1 + cz z <= hi`` with ``z`` an independent N(0, 1) (``cz``
    may be 0: the row then restricts ``w1``). 1-D Gauss-Legendre in ``w1`` after a sine
    (or square) substitution that removes the square-root behaviour of the chord at the
    ends of the disc; the chord in ``w2`` and the row in ``z`` are closed form.
    Returns (inside, outside).
    """
    det = B11 * B22 - B12 * B12
    # disc(w1) = -det w1^2 + 2 (B12 b2 - B22 b1) w1 + (b2^2 - B22 gam) >= 0
    qa = det
    qb = B12 * b2 - B22 * b1
    qc = b2 * b2 - B22 * gam
    dq = qb * qb + qa * qc
    if dq <= 0.0:
        return 0.0, 1.0
    sq = math.sqrt(dq)
    e_lo = (qb - sq) / qa
    e_hi = (qb + sq) / qa
    lo1, hi1 = e_lo, e_hi
    if cz == 0.0:
        if g == 0.0:
            if not (lo <= off <= hi):
                return 0.0, 1.0
        else:
            ra = (lo - off) / g
            rb = (hi - off) / g
            if ra > rb:
                ra, rb = rb, ra
            lo1 = max(lo1, ra)
            hi1 = min(hi1, rb)
    a = max(lo1, -WINDOW)
    b = min(hi1, WINDOW)
    if b <= a:
        return 0.0, 1.0
    free_lo = a == e_lo
    free_hi = b == e_hi
    pin = 0.0
    pfail = pout(a, b)  # mass of w1 outside the integrated range
    n = xg.shape[0]
    for k in range(n):
        x = xg[k]
        if free_lo and free_hi:
            th = 0.5 * math.pi * x
            mid = 0.5 * (a + b)
            h = 0.5 * (b - a)
            w1 = mid + h * math.sin(th)
            jac = h * math.cos(th) * 0.5 * math.pi
        elif free_lo:
            s = 0.5 * (x + 1.0)
            w1 = a + (b - a) * s * s
            jac = (b - a) * s
        elif free_hi:
            s = 0.5 * (x + 1.0)
            w1 = b - (b - a) * s * s
            jac = (b - a) * s
        else:
            w1 = 0.5 * (a + b) + 0.5 * (b - a) * x
            jac = 0.5 * (b - a)
        rad = det * (e_hi - w1) * (w1 - e_lo)
        r = math.sqrt(rad) if rad > 0.0 else 0.0
        c0 = -(B12 * w1 + b2)
        z2lo = (c0 - r) / B22
        z2hi = (c0 + r) / B22
        cin = pdiff(z2lo, z2hi)
        cout = pout(z2lo, z2hi)
        if cz > 0.0:
            ain = pdiff((lo - off - g * w1) / cz, (hi - off - g * w1) / cz)
            aout = pout((lo - off - g * w1) / cz, (hi - off - g * w1) / cz)
        else:
            ain = 1.0
            aout = 0.0
        wt = wg[k] * jac * npdf(w1)
        pin += wt * cin * ain
        pfail += wt * (cout + cin * aout)
    return pin, pfail


# ----------------------------------------------------------------------------- sequential levels
@numba.njit(cache=True)
def level_limits(i, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast):
    a = -np.inf
    b = np.inf
    if isq[i] == 1:
        blk = qblk[i]
        budget = qt[blk]
        for j in range(i):
            if isq[j] == 1 and qblk[j] == blk:
                dj = qd0[j]
                for c in range(j):
                    dj += qG[j, c] * v[c]
                budget -= qlam[j] * (v[j] + dj) ** 2
        if budget < 0.0:
            return 0.0, -1.0
        di = qd0[i]
        for c in range(i):
            di += qG[i, c] * v[c]
        h = math.sqrt(budget / qlam[i])
        a = -di - h
        b = -di + h
    for r in range(rlast.shape[0]):
        if rlast[r] != i:
            continue
        s = 0.0
        for c in range(i):
            s += rC[r, c] * v[c]
        p = rC[r, i]
        l = (rlo[r] - s) / p
        u = (rhi[r] - s) / p
        if p < 0.0:
            l, u = u, l
        if l > a:
            a = l
        if u < b:
            b = u
    return a, b


@numba.njit(cache=True)
def seq_gl(nv, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast, xg, wg):
    """Iterated Gauss-Legendre over levels 0..nv-2 (clipped to the window), closed-form last.

    Returns (inside, outside), both accumulated directly.
    """
    n = xg.shape[0]
    v = np.zeros(nv)
    if nv == 1:
        a, b = level_limits(0, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast)
        return pdiff(a, b), pout(a, b)
    k = np.zeros(nv, np.int64)
    lo_ = np.zeros(nv)
    hi_ = np.zeros(nv)
    wn = np.zeros(nv)
    Pacc = np.zeros(nv)
    Facc = np.zeros(nv)
    Fout = np.zeros(nv)
    i = 0
    a, b = level_limits(0, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast)
    Fout[0] = pout(a, b)
    lo_[0] = max(a, -WINDOW)
    hi_[0] = min(b, WINDOW)
    while True:
        if i == nv - 1:
            a, b = level_limits(i, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast)
            P = pdiff(a, b)
            F = pout(a, b)
            i -= 1
            Pacc[i] += wn[i] * P
            Facc[i] += wn[i] * F
            k[i] += 1
            continue
        if k[i] < n and lo_[i] < hi_[i]:
            h = 0.5 * (hi_[i] - lo_[i])
            z = lo_[i] + h * (xg[k[i]] + 1.0)
            v[i] = z
            wn[i] = h * wg[k[i]] * npdf(z)
            i += 1
            if i < nv - 1:
                a, b = level_limits(i, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast)
                Fout[i] = pout(a, b)
                lo_[i] = max(a, -WINDOW)
                hi_[i] = min(b, WINDOW)
                k[i] = 0
                Pacc[i] = 0.0
                Facc[i] = 0.0
            continue
        P = Pacc[i]
        F = Fout[i] + Facc[i]
        if i == 0:
            return P, F
        i -= 1
        Pacc[i] += wn[i] * P
        Facc[i] += wn[i] * F
        k[i] += 1


@numba.njit(cache=True)
def seq_qmc(nv, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast, npts, shifts, gens):
    """Genz sequential conditioning on a randomised Richtmyer lattice (tent-transformed).

    Returns (inside, standard error over the random shifts).
    """
    nsh = shifts.shape[0]
    means = np.zeros(nsh)
    v = np.zeros(nv)
    for sh in range(nsh):
        tot = 0.0
        for kp in range(1, npts + 1):
            prod = 1.0
            for i in range(nv):
                a, b = level_limits(i, v, isq, qblk, qlam, qd0, qG, qt, rC, rlo, rhi, rlast)
                if b <= a:
                    prod = 0.0
                    break
                pa = ndtr(a)
                pb = ndtr(b)
                e = pb - pa if pb - pa > 0.0 else pdiff(a, b)
                if e <= 0.0:
                    prod = 0.0
                    break
                prod *= e
                if i < nv - 1:
                    x = (kp * gens[i] + shifts[sh, i]) % 1.0
                    x = abs(2.0 * x - 1.0)
                    u = pa + x * e
                    z = ndtri(u)
                    if z < a:
                        z = a
                    if z > b:
                        z = b
                    v[i] = z
            tot += prod
        means[sh] = tot / npts
    m = means.mean()
    if nsh > 1:
        se = math.sqrt(((means - m) ** 2).sum() / (nsh * (nsh - 1)))
    else:
        se = 0.0
    return m, se


@numba.njit(cache=True)
def chord_levels(l0, l1, d0, d1, t, c1, c2, cz, lo, hi, xg_all, wg_all, goffs, rtol, atol):
    """Disc ``l0 (w1+d0)^2 + l1 (w2+d1)^2 <= t`` and row ``lo <= c1 w1 + c2 w2 + cz z <= hi``.

    Rotates (w1, w2) so that the row depends on the first coordinate only, then calls
    :func:`chord_rule` on nested Gauss-Legendre sizes until the change is below tolerance.
    Returns (inside, outside, err).
    """
    g = math.sqrt(c1 * c1 + c2 * c2)
    if g > 0.0:
        u1x, u1y = c1 / g, c2 / g
    else:
        u1x, u1y = 1.0, 0.0
    u2x, u2y = -u1y, u1x
    # B = Q^T diag(l) Q, b = Q^T diag(l) d, gam = sum l d^2 - t
    B11 = l0 * u1x * u1x + l1 * u1y * u1y
    B12 = l0 * u1x * u2x + l1 * u1y * u2y
    B22 = l0 * u2x * u2x + l1 * u2y * u2y
    ld0 = l0 * d0
    ld1 = l1 * d1
    b1 = u1x * ld0 + u1y * ld1
    b2 = u2x * ld0 + u2y * ld1
    gam = l0 * d0 * d0 + l1 * d1 * d1 - t
    czz = abs(cz)
    nlev = goffs.shape[0] - 1
    p0, f0 = chord_rule(B11, B12, B22, b1, b2, gam, g, czz, 0.0, lo, hi,
                        xg_all[goffs[0]:goffs[1]], wg_all[goffs[0]:goffs[1]])
    err = 0.0
    for lev in range(1, nlev):
        p1, f1 = chord_rule(B11, B12, B22, b1, b2, gam, g, czz, 0.0, lo, hi,
                            xg_all[goffs[lev]:goffs[lev + 1]], wg_all[goffs[lev]:goffs[lev + 1]])
        err, done = _refined(p0, f0, p1, f1, rtol, atol)
        p0, f0 = p1, f1
        if done:
            break
    return p0, f0, err


# ----------------------------------------------------------------------------- many poses
@numba.njit(cache=True)
def quad_marginal(H, c, Ah, mu, S):
    k = H.shape[0]
    H = np.ascontiguousarray(H)
    Ah = np.ascontiguousarray(Ah)
    c = np.ascontiguousarray(c)
    m = Ah @ (H @ mu - c)
    HA = Ah @ H
    Sm = HA @ S @ HA.T
    Sm = 0.5 * (Sm + Sm.T)
    lam, V = np.linalg.eigh(Sm)
    thr = max(RANK_TOL * max(lam[k - 1], 0.0), ABS_TOL)
    r = 0
    for j in range(k):
        if lam[j] > thr:
            r += 1
    lk = np.empty(r)
    dl = np.empty(r)
    Vk = np.empty((k, r))
    mm = 0.0
    for j in range(k):
        mm += m[j] * m[j]
    i = 0
    pp = 0.0
    for j in range(k):
        if lam[j] > thr:
            pj = 0.0
            for a in range(k):
                pj += V[a, j] * m[a]
                Vk[a, i] = V[a, j]
            lk[i] = lam[j]
            dl[i] = pj / math.sqrt(lam[j])
            pp += pj * pj
            i += 1
    t = 1.0 - max(mm - pp, 0.0)
    return lk, dl, t, Vk, HA


@numba.njit(cache=True, parallel=True)
def batch_kernel(qH, qc, qA, qk, rG, rlo, rhi, means, covs, d1, w1, o1, d2, w2, o2, d3, w3, o3, d4, w4, o4,
              xg, wg, go, rtol, atol, out_in, out_f, out_e, out_fast):
    n = means.shape[0]
    nq = qH.shape[0]
    nr = rG.shape[0]
    for p in numba.prange(n):
        mu = means[p]
        S = covs[p]
        nc = nq + nr
        pin = np.zeros(nc)
        pf = np.zeros(nc)
        pe = np.zeros(nc)
        qrank = np.zeros(max(nq, 1), np.int64)
        zero = False
        for b in range(nq):
            k = qk[b]
            lk, dl, t, Vk, HA = quad_marginal(qH[b, :k], qc[b, :k], qA[b, :k, :k], mu, S)
            r = lk.shape[0]
            qrank[b] = r
            if r == 0:
                a_in = 1.0 if t >= 0 else 0.0
                pin[b], pf[b], pe[b] = a_in, 1.0 - a_in, 0.0
            elif r == 1:
                pin[b], pf[b], pe[b] = gchi2_adapt(lk, dl, t, d1, w1, o1, rtol, atol)
            elif r == 2:
                pin[b], pf[b], pe[b] = gchi2_adapt(lk, dl, t, d2, w2, o2, rtol, atol)
            elif r == 3:
                pin[b], pf[b], pe[b] = gchi2_adapt(lk, dl, t, d3, w3, o3, rtol, atol)
            else:
                pin[b], pf[b], pe[b] = gchi2_adapt(lk, dl, t, d4, w4, o4, rtol, atol)
        for j in range(nr):
            m = 0.0
            for a in range(6):
                m += rG[j, a] * mu[a]
            gj = np.ascontiguousarray(rG[j])
            v = gj @ S @ gj
            if v <= 0.0:
                ok = rlo[j] <= m <= rhi[j]
                pin[nq + j] = 1.0 if ok else 0.0
                pf[nq + j] = 0.0 if ok else 1.0
            else:
                sd = math.sqrt(v)
                pin[nq + j] = pdiff((rlo[j] - m) / sd, (rhi[j] - m) / sd)
                pf[nq + j] = pout((rlo[j] - m) / sd, (rhi[j] - m) / sd)
        for j in range(nc):
            if pin[j] == 0.0:
                zero = True
        if zero:
            out_in[p], out_f[p], out_e[p], out_fast[p] = 0.0, 1.0, 0.0, True
            continue
        lb = pf.max()
        order = np.argsort(pf)
        keep = np.ones(nc, np.bool_)
        cum = 0.0
        for jj in range(nc):
            j = order[jj]
            if cum + pf[j] <= DROP_RTOL * lb:
                cum += pf[j]
                keep[j] = False
            else:
                break
        nkeep = 0
        last = -1
        for j in range(nc):
            if keep[j]:
                nkeep += 1
                last = j
        if nkeep == 0:
            out_in[p], out_f[p], out_e[p], out_fast[p] = 1.0, 0.0, 0.0, True
            continue
        if nkeep == 1:
            out_in[p], out_f[p], out_e[p], out_fast[p] = pin[last], pf[last], pe[last] + cum, True
            continue
        # one quadratic block of rank 2 and one interval row: the chord kernel
        nkq = 0
        nkr = 0
        bq = -1
        jr = -1
        for j in range(nc):
            if keep[j]:
                if j < nq:
                    nkq += 1
                    bq = j
                else:
                    nkr += 1
                    jr = j - nq
        if nkq == 1 and nkr == 1 and qrank[bq] == 2 and qk[bq] == 2:
            k = 2
            lk, dl, t, Vk, HA = quad_marginal(qH[bq, :k], qc[bq, :k], qA[bq, :k, :k], mu, S)
            g = np.ascontiguousarray(rG[jr])
            my = 0.0
            for a in range(6):
                my += g[a] * mu[a]
            vy = g @ S @ g
            sd = math.sqrt(vy)
            cyu = HA @ (S @ g)  # cov(y', row)
            c1 = 0.0
            c2 = 0.0
            for a in range(2):
                c1 += Vk[a, 0] * cyu[a]
                c2 += Vk[a, 1] * cyu[a]
            c1 /= math.sqrt(lk[0]) * sd
            c2 /= math.sqrt(lk[1]) * sd
            cz2 = 1.0 - c1 * c1 - c2 * c2
            cz = math.sqrt(cz2) if cz2 > 1e-24 else 0.0
            a_in, a_f, a_e = chord_levels(lk[0], lk[1], dl[0], dl[1], t, c1, c2, cz, (rlo[jr] - my) / sd,
                                          (rhi[jr] - my) / sd, xg, wg, go, rtol, atol)
            out_in[p], out_f[p], out_e[p], out_fast[p] = a_in, a_f, a_e + cum, True
            continue
        out_fast[p] = False
