"""The fused exact-propagation kernels (Numba): sampling, exact FK, pose deviation, membership.

The kernels take the flat arrays of :mod:`kinrel.reliability.montecarlo.compile` (see
:meth:`~kinrel.reliability.montecarlo.compile.Compiled.args` for their order); their Python
entry points are in :mod:`kinrel.reliability.montecarlo.sampling`.

Each sample's standard normals come from a counter-based stream keyed by (seed, global
sample index) (see :mod:`kinrel._numba.rng`), so every kernel gives bit-identical results
for the same seed whatever the chunking or the thread count; the Monte Carlo counts are
integers summed per block (exact inside, first-order inside, both, samples, and inside the
domain's position / orientation primitives, from the same samples).

One-sample helpers (``_params_from_z``, ``_pose``, ``_deviation``; used by the rare-event
code) and lane kernels: the sampling loops run :data:`LANES` samples at a time (see "lane
kernels" below), with no allocation per sample (scratch per 4096-sample block),
membership tested on ``R_dev`` itself by :func:`kinrel.domains.contains_lanes`, and each
lane's arithmetic identical to the one-sample helpers'.

Why this module is longer than the guide's 600 lines: the lane kernels deliberately
repeat the one-sample chain arithmetic (``_lane_pose`` ~ ``_pose``, ``_lane_params`` ~
``_params_from_z``) unrolled over the lanes — written as the same scalar operations in the
same order, so a sample's value does not depend on its lane and the lane code vectorises;
splitting the two copies over modules would hide that they must stay identical.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from kinrel._numba.rng import normals_lanes
from kinrel._numba.special import law_quantile, ndtri
from kinrel._numba.threads import run_ranges
from kinrel.domains.encoding import _nb_margin, contains_lanes, contains_lanes_of, margin_encoded
from kinrel.geometry.kernels import (
    IDENTITY,
    LANES,
    lane_const,
    lane_rotate,
    lane_set,
    times_const,
    times_rot,
    times_trans,
)

BLOCK = 4096  # samples per RNG block / per count record
# |d| below which cos/sin of a rotation deviation come from their series to d^6 / d^7:
# the first omitted terms, d^8/8! and d^9/9! (relative), are below 1e-18 at 0.02 rad
SERIES_MAX = 0.02


# ----------------------------------------------------------------------------- one-sample helpers
@nb.njit(cache=True, inline="always")
def _params_from_z(z, e, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal):
    """e = means + quantile_j(Phi((L z)_j)); normal laws: means + sigma (L z)_j.

    ``ldiag``/``oval`` hold L's diagonal / off-diagonal entries, already scaled by sigma
    on rows with a normal law; ``nonnormal`` lists the other rows (copula path).
    """
    k = z.shape[0]
    for r in range(k):
        e[r] = ldiag[r] * z[r]
    for t in range(orow.shape[0]):
        e[orow[t]] += oval[t] * z[ocol[t]]
    for t in range(nonnormal.shape[0]):
        r = nonnormal[t]
        e[r] = law_quantile(codes[r], lpar[r], e[r])
    for r in range(k):
        e[r] += means[r]


@nb.njit(cache=True, inline="always")
def _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, p):
    """T_nom^-1 T of the perturbed arm (R = R_dev, p = dp) into R, p.

    The rotation and position live in scalars (registers) while the chain is applied;
    a perturbed rotation by ``v0 + d`` uses the stored cos/sin of ``v0`` and a series
    for the small ``d`` (sin/cos only when |d| >= SERIES_MAX).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = IDENTITY
    for t in range(kinds.shape[0]):
        kd = kinds[t]
        if kd == 6:
            r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = times_const(
                consts, cidx[t], r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
        elif kd < 3:
            p0, p1, p2 = times_trans(kd, vals[t] + e[pmap[t]], r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
        else:
            d = e[pmap[t]]
            if abs(d) < SERIES_MAX:  # series: truncation below d^8/8! < 1e-18, i.e. rounding
                d2 = d * d
                cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
                sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))))
            else:
                cd = math.cos(d)
                sd = math.sin(d)
            c = c0[t] * cd - s0[t] * sd
            s = s0[t] * cd + c0[t] * sd
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = times_rot(kd, c, s, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    R[0, 0] = r00
    R[0, 1] = r01
    R[0, 2] = r02
    R[1, 0] = r10
    R[1, 1] = r11
    R[1, 2] = r12
    R[2, 0] = r20
    R[2, 1] = r21
    R[2, 2] = r22
    p[0] = p0
    p[1] = p1
    p[2] = p2


@nb.njit(cache=True, inline="always")
def _log_R(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """log(R) as a rotation vector (robust near 0 and near pi)."""
    v0 = 0.5 * (r21 - r12)
    v1 = 0.5 * (r02 - r20)
    v2 = 0.5 * (r10 - r01)
    s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    if c > -0.9:
        if s < 1e-4 and c > 0.0:
            s2 = s * s
            f = 1.0 + s2 * (1.0 / 6.0 + s2 * (3.0 / 40.0))  # asin(s)/s
        else:
            f = math.atan2(s, c) / s if s > 0.0 else 1.0
        return f * v0, f * v1, f * v2
    th = math.atan2(s, c)
    om = 1.0 - c
    b00 = r00 - c
    b11 = r11 - c
    b22 = r22 - c
    if b00 >= b11 and b00 >= b22:
        a0 = math.sqrt(max(b00 / om, 0.0))
        a1 = 0.5 * (r01 + r10) / (om * a0)
        a2 = 0.5 * (r02 + r20) / (om * a0)
    elif b11 >= b22:
        a1 = math.sqrt(max(b11 / om, 0.0))
        a0 = 0.5 * (r01 + r10) / (om * a1)
        a2 = 0.5 * (r12 + r21) / (om * a1)
    else:
        a2 = math.sqrt(max(b22 / om, 0.0))
        a0 = 0.5 * (r02 + r20) / (om * a2)
        a1 = 0.5 * (r12 + r21) / (om * a2)
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    sg = 1.0 if a0 * v0 + a1 * v1 + a2 * v2 >= 0.0 else -1.0
    return sg * th * a0 / n, sg * th * a1 / n, sg * th * a2 / n


@nb.njit(cache=True, inline="always")
def _deviation(R, p, x):
    """x = (dp, log(R_dev)) (rotation vector, robust near 0 and near pi)."""
    x[0] = p[0]
    x[1] = p[1]
    x[2] = p[2]
    x[3], x[4], x[5] = _log_R(R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])


@nb.njit(cache=True)
def _linear_margin(x, qM, qo, qptr, rG, rlo, rhi):
    """Margin (unitless, > 0 inside) of x in the first-order domain (see linear_domain)."""
    m = np.inf
    for b in range(qptr.shape[0] - 1):
        s = 0.0
        for r in range(qptr[b], qptr[b + 1]):
            y = -qo[r]
            for c in range(6):
                y += qM[r, c] * x[c]
            s += y * y
        m = min(m, 1.0 - math.sqrt(s))
    for r in range(rG.shape[0]):
        g = 0.0
        for c in range(6):
            g += rG[r, c] * x[c]
        sc = max(abs(rlo[r]), abs(rhi[r]))
        if rlo[r] > -np.inf:
            m = min(m, (g - rlo[r]) / sc)
        if rhi[r] < np.inf:
            m = min(m, (rhi[r] - g) / sc)
    return m


# ----------------------------------------------------------------------------- lane kernels
# The sampling loops work on LANES samples at a time, each quantity stored as a row of a
# (rows, LANES) scratch array allocated once per 4096-sample block: the chain is then a
# sequence of short independent loops over the lanes (no loop-carried dependency, so the
# CPU overlaps the samples and LLVM vectorises the arithmetic), the domain test is one
# branch-free loop per primitive (:func:`kinrel.domains.contains_lanes`, on R_dev itself:
# no rotation log), and every lane does exactly the operations of the one-sample helpers
# above, in the same order, so a sample's value does not depend on its lane. A partial
# group of lanes is computed in full and only its valid lanes are counted. LANES (64) is the
# batched FK's (kinrel.geometry.kernels), whose chain operations these share.


@nb.njit(cache=True, inline="always")
def lane_scratch(k):
    """The scratch of one lane loop for k parameters: the normals' stream states S (LANES,)
    uint64; the lanes' Z, E (k, LANES), P (12, LANES), W (4, LANES) and F (3, LANES) bool."""
    L = LANES
    return (np.empty(L, dtype=np.uint64), np.empty((k, L)), np.empty((k, L)), np.empty((12, L)), np.empty((4, L)),
            np.empty((3, L), dtype=np.bool_))


@nb.njit(cache=True)
def _plain_row(r, orow, nonnormal):
    """Whether parameter row r has a normal law and no off-diagonal term of L."""
    for t in range(orow.shape[0]):
        if orow[t] == r:
            return False
    if nonnormal is not None:
        for t in range(nonnormal.shape[0]):
            if nonnormal[t] == r:
                return False
    return True


@nb.njit(cache=True)
def _lane_params(Z, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal):
    """E = means + quantile(L Z) over the lanes (same operations as _params_from_z).

    A row with a normal law and no off-diagonal term is ``means + ldiag z`` in one pass (the
    same two roundings as _params_from_z's, without writing and re-reading E in between)."""
    k, L = Z.shape
    for r in range(k):
        dg = ldiag[r]
        if _plain_row(r, orow, nonnormal):
            m = means[r]
            for l in range(L):
                E[r, l] = dg * Z[r, l] + m
        else:
            for l in range(L):
                E[r, l] = dg * Z[r, l]
    for t in range(orow.shape[0]):
        r = orow[t]
        c = ocol[t]
        v = oval[t]
        for l in range(L):
            E[r, l] += v * Z[c, l]
    if nonnormal is not None:  # None: every law is normal (then the law quantiles are not compiled)
        for t in range(nonnormal.shape[0]):
            r = nonnormal[t]
            cd = codes[r]
            row = lpar[r]
            for l in range(L):
                E[r, l] = law_quantile(cd, row, E[r, l])
    # the other rows' means, each row once
    for r in range(k):
        if not _plain_row(r, orow, nonnormal):
            m = means[r]
            for l in range(L):
                E[r, l] += m


@nb.njit(cache=True, inline="always")
def _lane_small(E, pa, pb):
    """Whether every lane's deviations in rows ``pa`` and ``pb`` take the series (|d| < SERIES_MAX)."""
    big = 0
    for l in range(LANES):
        big += (not abs(E[pa, l]) < SERIES_MAX) + (not abs(E[pb, l]) < SERIES_MAX)
    return big == 0


@nb.njit(cache=True, inline="always")
def _series_cs(ct, st, d):
    """(cos, sin) of v0 + d from cos/sin of v0 and the series of the small d (|d| < SERIES_MAX)."""
    d2 = d * d
    cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))))
    return ct * cd - st * sd, st * cd + ct * sd


@nb.njit(cache=True, inline="always")
def _lane_dh(P, E, W, p0, ctz, stz, pz, vz, px, vx, p1, ctx, stx):
    """One DH joint ``Rz Tz Tx Rx`` on every lane (the four elementaries of :func:`_lane_pose`,
    same operations in the same order, so the same bits).

    ``p0``/``p1`` are the parameter rows of the rotations (both all-small: the series),
    ``ctz, stz``/``ctx, stx`` their nominal cos/sin, ``pz``/``px`` the parameter rows of
    the translations and ``vz``/``vx`` their nominal values; W (4, LANES) is scratch.

    First both rotations' cos/sin on every lane (into W), then the pose row by row: a row of
    R (x0, x1, x2) turns about z into (y0, y1, x2), the position's entry of that row moves by
    ``(vz + dz) x2`` (Tz: column 2, which Rz leaves) and ``(vx + dx) y0`` (Tx: the new column
    0), and (y1, x2) turn about x. Three entries and a few scalars live at a time: with the
    whole pose in registers (twelve values per lane and their temporaries) the loop spills on
    16 vector registers (AVX2) and runs about a fifth slower.
    """
    L = LANES
    for l in range(L):
        c, s = _series_cs(ctz, stz, E[p0, l])
        W[0, l] = c
        W[1, l] = s
        c, s = _series_cs(ctx, stx, E[p1, l])
        W[2, l] = c
        W[3, l] = s
    for row in range(3):
        a = 3 * row
        for l in range(L):
            c = W[0, l]
            s = W[1, l]
            x0 = P[a, l]
            x1 = P[a + 1, l]
            x2 = P[a + 2, l]
            y0 = x0 * c + x1 * s  # times_rot(RZ) of the row
            y1 = x1 * c - x0 * s
            q = P[9 + row, l] + (vz + E[pz, l]) * x2  # times_trans(TZ), then (TX)
            P[9 + row, l] = q + (vx + E[px, l]) * y0
            c = W[2, l]
            s = W[3, l]
            P[a, l] = y0  # times_rot(RX)
            P[a + 1, l] = y1 * c + x2 * s
            P[a + 2, l] = x2 * c - y1 * s


@nb.njit(cache=True)
def _lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, E, P, W):
    """P (12, L) = T_nom^-1 T of each lane's perturbed arm (R_dev row-major, dp); as _pose.

    Elementaries are applied one at a time over the lanes, except a DH joint ``Rz Tz Tx
    Rx`` whose four parameters all vary and whose rotation deviations are small on every
    lane, which :func:`_lane_dh` applies in one go (the usual Monte Carlo chain), and a
    leading constant, applied once to the identity and copied to every lane. W (4, L) is
    scratch (the rotations' cos/sin).
    """
    L = LANES
    T = kinds.shape[0]
    lead = T > 0 and kinds[0] == 6
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = IDENTITY
    if lead:
        r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = times_const(
            consts, cidx[0], r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
    lane_set(P, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
    C = W[0]
    Sn = W[1]
    t = 1 if lead else 0
    while t < T:
        kd = kinds[t]
        if (kd == 5 and t + 3 < T and kinds[t + 1] == 2 and kinds[t + 2] == 0 and kinds[t + 3] == 3
                and _lane_small(E, pmap[t], pmap[t + 3])):
            _lane_dh(P, E, W, pmap[t], c0[t], s0[t], pmap[t + 1], vals[t + 1], pmap[t + 2], vals[t + 2],
                     pmap[t + 3], c0[t + 3], s0[t + 3])
            t += 4
            continue
        if kd == 6:
            lane_const(P, consts, cidx[t])
        elif kd < 3:
            pm = pmap[t]
            v0 = vals[t]
            for l in range(L):
                v = v0 + E[pm, l]
                P[9, l] += v * P[kd, l]
                P[10, l] += v * P[3 + kd, l]
                P[11, l] += v * P[6 + kd, l]
        else:
            pm = pmap[t]
            ct = c0[t]
            st = s0[t]
            if _lane_small(E, pm, pm):  # the usual case: the series on every lane, branch-free
                for l in range(L):
                    C[l], Sn[l] = _series_cs(ct, st, E[pm, l])
            else:
                for l in range(L):
                    d = E[pm, l]
                    if abs(d) < SERIES_MAX:
                        C[l], Sn[l] = _series_cs(ct, st, d)
                    else:
                        cd = math.cos(d)
                        sd = math.sin(d)
                        C[l] = ct * cd - st * sd
                        Sn[l] = st * cd + ct * sd
            lane_rotate(P, kd, C, Sn)
        t += 1


@nb.njit(cache=True, inline="always")
def _lane_x(P, l):
    """The deviation vector (dp, log R_dev) of lane l."""
    w0, w1, w2 = _log_R(P[0, l], P[1, l], P[2, l], P[3, l], P[4, l], P[5, l], P[6, l], P[7, l], P[8, l])
    return P[9, l], P[10, l], P[11, l], w0, w1, w2


@nb.njit(cache=True)
def _lane_margins(dcodes, dparams, P, M):
    """M[l] = the exact margin (kinrel.domains.margin_encoded) of lane l's deviation vector."""
    for l in range(P.shape[1]):
        x0, x1, x2, x3, x4, x5 = _lane_x(P, l)
        M[l] = _nb_margin(dcodes, dparams, x0, x1, x2, x3, x4, x5)


@nb.njit(cache=True, inline="always")
def _lane_linear_rows(J, E, XL, j0, j1, L):
    """XL[r, l] += J[r, j] E[j, l] for j = j0 .. j1 - 1 (at most 4) in turn, the six rows at once."""
    for jj in range(j0, j1):
        v0 = J[0, jj]
        v1 = J[1, jj]
        v2 = J[2, jj]
        v3 = J[3, jj]
        v4 = J[4, jj]
        v5 = J[5, jj]
        for l in range(L):
            e = E[jj, l]
            XL[0, l] += v0 * e
            XL[1, l] += v1 * e
            XL[2, l] += v2 * e
            XL[3, l] += v3 * e
            XL[4, l] += v4 * e
            XL[5, l] += v5 * e


@nb.njit(cache=True)
def _lane_linear(J, E, XL):
    """XL[:6, l] = J e of lane l (the first-order deviation), summed over the parameters in order.

    Four parameters per pass over the lanes, each row's running sum kept in a register
    across them: the additions of ``XL[r, l] += J[r, j] E[j, l]`` for j = 0, 1, ... in that
    order, with a quarter of the loads and stores. The 24 coefficients of a pass are named
    scalars on purpose: written as a loop over the rows, they are reloaded per lane and the
    pass runs 2.5 times slower.
    """
    k, L = E.shape
    for r in range(6):
        for l in range(L):
            XL[r, l] = 0.0
    j = 0
    while j + 4 <= k:
        a0 = J[0, j]
        a1 = J[0, j + 1]
        a2 = J[0, j + 2]
        a3 = J[0, j + 3]
        b0 = J[1, j]
        b1 = J[1, j + 1]
        b2 = J[1, j + 2]
        b3 = J[1, j + 3]
        c0 = J[2, j]
        c1 = J[2, j + 1]
        c2 = J[2, j + 2]
        c3 = J[2, j + 3]
        d0 = J[3, j]
        d1 = J[3, j + 1]
        d2 = J[3, j + 2]
        d3 = J[3, j + 3]
        f0 = J[4, j]
        f1 = J[4, j + 1]
        f2 = J[4, j + 2]
        f3 = J[4, j + 3]
        g0 = J[5, j]
        g1 = J[5, j + 1]
        g2 = J[5, j + 2]
        g3 = J[5, j + 3]
        for l in range(L):
            e0 = E[j, l]
            e1 = E[j + 1, l]
            e2 = E[j + 2, l]
            e3 = E[j + 3, l]
            XL[0, l] = (((XL[0, l] + a0 * e0) + a1 * e1) + a2 * e2) + a3 * e3
            XL[1, l] = (((XL[1, l] + b0 * e0) + b1 * e1) + b2 * e2) + b3 * e3
            XL[2, l] = (((XL[2, l] + c0 * e0) + c1 * e1) + c2 * e2) + c3 * e3
            XL[3, l] = (((XL[3, l] + d0 * e0) + d1 * e1) + d2 * e2) + d3 * e3
            XL[4, l] = (((XL[4, l] + f0 * e0) + f1 * e1) + f2 * e2) + f3 * e3
            XL[5, l] = (((XL[5, l] + g0 * e0) + g1 * e1) + g2 * e2) + g3 * e3
        j += 4
    _lane_linear_rows(J, E, XL, j, k, L)


@nb.njit(cache=True)
def _lane_linear_margins(J, E, XL, x, M, qM, qo, qptr, rG, rlo, rhi):
    """M[l] = the first-order margin (_linear_margin) of lane l's J e (x: (6,) scratch)."""
    L = E.shape[1]
    _lane_linear(J, E, XL)
    for l in range(L):
        for r in range(6):
            x[r] = XL[r, l]
        M[l] = _linear_margin(x, qM, qo, qptr, rG, rlo, rhi)


@nb.njit(cache=True)
def _lane_linear_inside(J, E, XL, G, qM, qo, qptr, rG, rlo, rhi):
    """G[l] = first-order pose J e of lane l inside the first-order domain (see linear_domain)."""
    L = E.shape[1]
    _lane_linear(J, E, XL)
    for l in range(L):
        G[l] = True
    for b in range(qptr.shape[0] - 1):
        for l in range(L):
            XL[6, l] = 0.0
        for r in range(qptr[b], qptr[b + 1]):
            o = qo[r]
            m0, m1, m2, m3, m4, m5 = qM[r, 0], qM[r, 1], qM[r, 2], qM[r, 3], qM[r, 4], qM[r, 5]
            for l in range(L):
                y = m0 * XL[0, l] + m1 * XL[1, l] + m2 * XL[2, l] + m3 * XL[3, l] + m4 * XL[4, l] + m5 * XL[5, l] - o
                XL[6, l] += y * y
        for l in range(L):
            G[l] = G[l] & (XL[6, l] <= 1.0)
    for r in range(rG.shape[0]):
        lo = rlo[r]
        hi = rhi[r]
        m0, m1, m2, m3, m4, m5 = rG[r, 0], rG[r, 1], rG[r, 2], rG[r, 3], rG[r, 4], rG[r, 5]
        for l in range(L):
            g = m0 * XL[0, l] + m1 * XL[1, l] + m2 * XL[2, l] + m3 * XL[3, l] + m4 * XL[4, l] + m5 * XL[5, l]
            G[l] = G[l] & (g >= lo) & (g <= hi)


@nb.njit(cache=True, nogil=True)
def block_counts(t0, t1, keys, tcell, tstart, tsize, do_lin, kinds, vals, c0, s0, pmap, cidx, consts,
                 means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams,
                 ksph, kell, kcyl, kbox, kabd, kaba, kcone, kgeo, kcpl, J, qM, qo, qptr, rG, rlo, rhi, out):
    """Counts (the columns of COUNT_COLUMNS) of one block of samples per task t in t0 .. t1 - 1:
    samples tstart[t] .. tstart[t] + tsize[t] - 1 of the stream keys[c] of cell c = tcell[t],
    with that cell's chain arrays vals[c], c0[c], s0[c], consts[c] and J[c] (see count_cells);
    ``ksph .. kcpl`` the domain's primitive types (:func:`~kinrel.domains.encoding.contains_lanes_of`:
    None compiles without one) and ``nonnormal`` None for normal laws only (see
    :meth:`~kinrel.reliability.montecarlo.compile.BatchChain.count_args`).

    Serial and without the GIL (``count_cells`` runs disjoint task ranges on threads,
    :func:`kinrel._numba.threads.run_ranges`): a parallel loop would compile its body twice. The
    lane kernels (normals, parameters, chain, membership, first-order membership) are ordinary
    calls, one each per lane group: inlined here in Numba's IR, their IR was deep-copied and
    typed again, about 3 s of every first run (benchmarks/profile_compile.py) for a few per cent
    of speed (their arrays' reference counting, per group of LANES samples). A task's counts
    depend only on its row."""
    k = means.shape[0]
    L = LANES
    for t in range(t0, t1):
        S, Z, E, P, W, F = lane_scratch(k)
        XL = np.empty((7, L))
        G = np.empty(L, dtype=np.bool_)
        c = tcell[t]
        key = keys[c]
        vc = vals[c]
        c0c = c0[c]
        s0c = s0[c]
        kc = consts[c]
        Jc = J[c]
        i0 = tstart[t]
        i1 = i0 + tsize[t]
        ny = 0
        nc = 0
        nyc = 0
        npos = 0
        nori = 0
        npc = 0
        noc = 0
        for g0 in range(i0, i1, L):
            nl = min(L, i1 - g0)
            normals_lanes(key, g0, S, Z)
            _lane_params(Z, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _lane_pose(kinds, vc, c0c, s0c, pmap, cidx, kc, E, P, W)
            contains_lanes_of(dcodes, dparams, P, F, ksph, kell, kcyl, kbox, kabd, kaba, kcone, kgeo, kcpl)
            for l in range(nl):
                npos += F[0, l]
                nori += F[1, l]
                ny += F[2, l]
            if do_lin:
                _lane_linear_inside(Jc, E, XL, G, qM, qo, qptr, rG, rlo, rhi)
                for l in range(nl):
                    nc += G[l]
                    nyc += G[l] & F[2, l]
                    npc += G[l] & F[0, l]
                    noc += G[l] & F[1, l]
        out[t, 0] = ny
        out[t, 1] = nc
        out[t, 2] = nyc
        out[t, 3] = i1 - i0
        out[t, 4] = npos
        out[t, 5] = nori
        out[t, 6] = npc
        out[t, 7] = noc


@nb.njit(cache=True)
def _lane_points(Z, i0, n, uniform, Zl):
    """Lanes from given points (normals, or uniforms through the inverse CDF); 0 past n."""
    k, L = Zl.shape
    for j in range(k):
        for l in range(L):
            i = i0 + l
            if i < n:
                Zl[j, l] = ndtri(Z[i, j]) if uniform else Z[i, j]
            else:
                Zl[j, l] = 0.0


@nb.njit(cache=True, parallel=True)
def _eval_points(Z, uniform, do_lin, kinds, vals, c0, s0, pmap, cidx, consts,
                 means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi, out_m, out_ml):
    """Margins of the exact (and linear) pose at given points: independent standard
    normals Z (n, k), or uniforms when ``uniform`` (mapped by the inverse normal CDF)."""
    n, k = Z.shape
    L = LANES
    nblk = (n + 1023) // 1024
    for b in nb.prange(nblk):
        Zl = np.empty((k, L))
        E = np.empty((k, L))
        P = np.empty((12, L))
        W = np.empty((4, L))
        M = np.empty(L)
        XL = np.empty((6, L))
        x = np.empty(6)
        i1 = min(n, b * 1024 + 1024)
        for g0 in range(b * 1024, i1, L):
            _lane_points(Z, g0, n, uniform, Zl)
            _lane_params(Zl, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, E, P, W)
            _lane_margins(dcodes, dparams, P, M)
            nl = min(L, i1 - g0)
            for l in range(nl):
                out_m[g0 + l] = M[l]
            if do_lin:
                _lane_linear_margins(J, E, XL, x, M, qM, qo, qptr, rG, rlo, rhi)
                for l in range(nl):
                    out_ml[g0 + l] = M[l]


@nb.njit(cache=True, parallel=True)
def _inside_points(Z, uniform, kinds, vals, c0, s0, pmap, cidx, consts,
                   means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, out):
    """Per-1024-block counts (inside, inside position part, inside orientation part) at points Z."""
    n, k = Z.shape
    L = LANES
    nblk = (n + 1023) // 1024
    for b in nb.prange(nblk):
        Zl = np.empty((k, L))
        E = np.empty((k, L))
        P = np.empty((12, L))
        W = np.empty((4, L))
        F = np.empty((3, L), dtype=np.bool_)
        i1 = min(n, b * 1024 + 1024)
        ny = 0
        npos = 0
        nori = 0
        for g0 in range(b * 1024, i1, L):
            _lane_points(Z, g0, n, uniform, Zl)
            _lane_params(Zl, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, E, P, W)
            contains_lanes(dcodes, dparams, P, F)
            for l in range(min(L, i1 - g0)):
                npos += F[0, l]
                nori += F[1, l]
                ny += F[2, l]
        out[b, 0] = ny
        out[b, 1] = npos
        out[b, 2] = nori


# _dev_samples comes as a serial GIL-free kernel over a range of blocks (_dev_samples_blocks,
# each block's outputs its own) and a Python function that runs it on threads
# (kinrel._numba.threads.run_ranges): as a Numba parallel loop its body was compiled again, with
# the parfor machinery, some 4 s of a first report; the samples are the same for any thread
# count, and it runs as fast (measured back to back). The other kernels here stay parallel
# loops: as ordinary kernels the point kernels ran 5-15 % slower, the analytic batch a quarter
# and the directional IS (rare.py) four times.
def _dev_samples(*args) -> None:
    """Deviation vectors, parameters and membership of samples start.. (:func:`_dev_samples_blocks`, 4096 a block)."""
    X = args[-3]
    run_ranges(_dev_samples_blocks, (X.shape[0] + 4095) // 4096, *args)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _dev_samples_blocks(b0, b1, key, start, kinds, vals, c0, s0, pmap, cidx, consts, means, codes, lpar, ldiag, orow,
                        ocol, oval, nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi, X, E, inside):
    """Deviation vectors X (n, 6), parameters E (n, k) and membership of samples start..,
    blocks b0 .. b1 - 1 of 4096 samples."""
    n = X.shape[0]
    k = means.shape[0]
    L = LANES
    for b in range(b0, b1):
        S, Z, El, P, W, F = lane_scratch(k)
        i1 = min(n, b * 4096 + 4096)
        for g0 in range(b * 4096, i1, L):
            normals_lanes(key, start + g0, S, Z)
            _lane_params(Z, El, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, El, P, W)
            contains_lanes(dcodes, dparams, P, F)
            for l in range(min(L, i1 - g0)):
                i = g0 + l
                x0, x1, x2, x3, x4, x5 = _lane_x(P, l)
                X[i, 0] = x0
                X[i, 1] = x1
                X[i, 2] = x2
                X[i, 3] = x3
                X[i, 4] = x4
                X[i, 5] = x5
                inside[i] = F[2, l]
                for j in range(k):
                    E[i, j] = El[j, l]


@nb.njit(cache=True, parallel=True)
def _cell_deviations(E, kinds, vals, c0, s0, pmap, cidx, consts, dcodes, dparams, X, inside):
    """Exact deviations X (C, N, 6) and membership of explicit parameter draws E (C, N, k)."""
    C = vals.shape[0]
    N = E.shape[1]
    nb_ = (N + 255) // 256
    for t in nb.prange(C * nb_):
        c = t // nb_
        b = t % nb_
        R = np.empty((3, 3))
        p = np.empty(3)
        x = np.empty(6)
        for i in range(b * 256, min(N, b * 256 + 256)):
            _pose(kinds, vals[c], c0[c], s0[c], pmap, cidx, consts[c], E[c, i], R, p)
            _deviation(R, p, x)
            inside[c, i] = margin_encoded(dcodes, dparams, x) >= 0.0
            for r in range(6):
                X[c, i, r] = x[r]
