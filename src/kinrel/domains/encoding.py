"""The Numba side of the tolerance domains: their flat encoding and its margins and memberships.

Encoding contract
-----------------
:meth:`kinrel.domains.Domain.encode` gives ``codes = [n, type_0, offset_0, type_1,
offset_1, ...]``: ``n`` primitives, the parameters of primitive ``i`` starting at
``params[offset_i]``; the type codes are the constants below. The margin of the whole
domain is the minimum over primitives (products and intersections are flattened), so
``margin_encoded(*d.encode(), x) == d.margin(x)`` to rounding for any non-Predicate ``d``.

Everything here is allocation-free: scalars and tuples only, no arrays are created per
call. The per-sample margin (:func:`_nb_margin`, :func:`_nb_primitive_margin6`) is inlined
into its callers by Numba (a Numba call that passes arrays to a function that is not
inlined reference-counts them on every call). The lane membership :func:`contains_lanes`
is an ordinary compiled function, called once per lane group (its reference counting is
shared by the group's samples): inlined in Numba's IR into the Monte Carlo counting kernel, its
IR was copied and typed again there, seconds of every first run for a few per cent of speed.
The small helpers of a primitive, called several times in it, are ordinary compiled
functions, which LLVM inlines where they are called: inlining them in Numba's IR typed each
copy again and doubled the first-run compilation of :func:`contains_lanes`
(benchmarks/profile_compile.py).

Two entry families:

* margins of a deviation vector x = (dp, dw): :func:`margin_encoded` (x6 array),
  :func:`contains_encoded`, and :func:`_nb_margin` (six scalars, inlined into the Monte
  Carlo kernels);
* membership of *pose lanes* for the sampling loops, :func:`contains_lanes`: a batch of
  deviation poses stored as ``P (12, L)`` (rows 0-8: ``R_dev`` row-major, rows 9-11:
  ``dp``), tested primitive by primitive over all lanes with branch-free arithmetic on
  ``R_dev`` itself (no rotation log / exponential; ``|atan2(y, x)| <= d`` is tested as
  ``x sin d - |y| cos d >= 0``), with the position / orientation / whole-domain
  membership kept apart; :func:`contains_lanes_of` is the same with one argument per
  primitive type, None to compile without it (the Monte Carlo counting kernel passes
  :func:`present_kinds` of its domain).

The unrolled per-primitive formulas of :func:`_nb_primitive_margin6` and
:func:`contains_lanes` are the NumPy margins of :mod:`kinrel.domains.position`,
:mod:`~kinrel.domains.orientation` and :mod:`~kinrel.domains.pose` written out on scalars
(the tests compare them on every primitive).
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "margin_encoded",
    "contains_encoded",
    "contains_lanes",
    "contains_lanes_of",
    "present_kinds",
    "LANE_KINDS",
    "SPHERE",
    "ELLIPSOID",
    "CYLINDER",
    "BOX",
    "ANGLEBOX_DEV",
    "ANGLEBOX_ABS",
    "CONE",
    "GEODESIC",
    "COUPLED",
]

# primitive type codes of the flat encoding (position ones first: the code order is used)
SPHERE, ELLIPSOID, CYLINDER, BOX, ANGLEBOX_DEV, ANGLEBOX_ABS, CONE, GEODESIC, COUPLED = range(1, 10)
#: The primitive types in the order of :func:`contains_lanes_of`'s type arguments.
LANE_KINDS = (SPHERE, ELLIPSOID, CYLINDER, BOX, ANGLEBOX_DEV, ANGLEBOX_ABS, CONE, GEODESIC, COUPLED)
# constraint groups of the lane membership (rows of contains_lanes' F)
_POS_GROUP, _ORI_GROUP, _POSE_GROUP = 0, 1, 2


@numba.njit(cache=True)
def _nb_group(t):
    """Constraint group of a primitive type: 0 position, 1 orientation, 2 both (coupled)."""
    if t <= BOX:
        return _POS_GROUP
    if t == COUPLED:
        return _POSE_GROUP
    return _ORI_GROUP


@numba.njit(cache=True, inline="always")
def _nb_exp_ab(w0, w1, w2):
    """(a, b) of R = I + a K + b K^2 for the rotation vector w (sin th / th, (1 - cos th) / th^2)."""
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    if t2 < 4e-4:  # |w| < 0.02: the series is exact to rounding (next term < 1e-19)
        a = 1.0 - t2 * (1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0))))
        b = 0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 * (1.0 / 40320.0 - t2 * (1.0 / 3628800.0))))
    else:
        th = np.sqrt(t2)
        sh = np.sin(0.5 * th)
        ch = np.cos(0.5 * th)
        a = 2.0 * sh * ch / th
        b = 2.0 * sh * sh / t2  # 1 - cos th = 2 sin^2(th/2): no cancellation
    return a, b


@numba.njit(cache=True, inline="always")
def _nb_rotvec_to_matrix(w0, w1, w2):
    """Rodrigues: the nine entries (row-major) of exp([w]x), as a tuple of scalars."""
    a, b = _nb_exp_ab(w0, w1, w2)
    q00 = w0 * w0
    q11 = w1 * w1
    q22 = w2 * w2
    q01 = b * w0 * w1
    q02 = b * w0 * w2
    q12 = b * w1 * w2
    return (
        1.0 - b * (q11 + q22), q01 - a * w2, q02 + a * w1,
        q01 + a * w2, 1.0 - b * (q00 + q22), q12 - a * w0,
        q02 - a * w1, q12 + a * w0, 1.0 - b * (q00 + q11),
    )


@numba.njit(cache=True)
def _nb_wpr(r00, r01, r10, r11, r20, r21, r22):
    """FANUC W, P, R of a rotation matrix from the entries they need (as :func:`matrix_to_wpr`)."""
    sp = min(1.0, max(-1.0, -r20))
    cp = np.hypot(r00, r10)
    p = np.arctan2(sp, cp)
    if cp < 1e-12:
        return 0.0, p, np.arctan2(-r01, r11)
    return np.arctan2(r21, r22), p, np.arctan2(r10, r00)


@numba.njit(cache=True)
def _nb_wrap(a):
    return ((a + np.pi) % (2.0 * np.pi)) - np.pi


@numba.njit(cache=True)
def _nb_tilt_R(r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2):
    """Angle between the axis a and R a."""
    b0 = r00 * a0 + r01 * a1 + r02 * a2
    b1 = r10 * a0 + r11 * a1 + r12 * a2
    b2 = r20 * a0 + r21 * a1 + r22 * a2
    c0 = a1 * b2 - a2 * b1
    c1 = a2 * b0 - a0 * b2
    c2 = a0 * b1 - a1 * b0
    return np.arctan2(np.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a0 * b0 + a1 * b1 + a2 * b2)


@numba.njit(cache=True, inline="always")
def _nb_tilt(w0, w1, w2, a0, a1, a2):
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _nb_rotvec_to_matrix(w0, w1, w2)
    return _nb_tilt_R(r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2)


@numba.njit(cache=True)
def _nb_axial_radial(x0, x1, x2, p, o):
    # p[o:o+12]: axis, e1, e2, center
    v0 = x0 - p[o + 9]
    v1 = x1 - p[o + 10]
    v2 = x2 - p[o + 11]
    ax = v0 * p[o] + v1 * p[o + 1] + v2 * p[o + 2]
    r1 = v0 * p[o + 3] + v1 * p[o + 4] + v2 * p[o + 5]
    r2 = v0 * p[o + 6] + v1 * p[o + 7] + v2 * p[o + 8]
    return ax, np.hypot(r1, r2)


@numba.njit(cache=True)
def _nb_anglebox_R(t, p, o, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """AngleBox margin from R_dev's entries (ANGLEBOX_ABS composes with the nominal first)."""
    if t == ANGLEBOX_DEV:
        w, pp, r = _nb_wpr(r00, r01, r10, r11, r20, r21, r22)
    else:
        n = o + 4  # R_nom row-major
        m00 = p[n] * r00 + p[n + 1] * r10 + p[n + 2] * r20
        m01 = p[n] * r01 + p[n + 1] * r11 + p[n + 2] * r21
        m10 = p[n + 3] * r00 + p[n + 4] * r10 + p[n + 5] * r20
        m11 = p[n + 3] * r01 + p[n + 4] * r11 + p[n + 5] * r21
        m20 = p[n + 6] * r00 + p[n + 7] * r10 + p[n + 8] * r20
        m21 = p[n + 6] * r01 + p[n + 7] * r11 + p[n + 8] * r21
        m22 = p[n + 6] * r02 + p[n + 7] * r12 + p[n + 8] * r22
        w, pp, r = _nb_wpr(m00, m01, m10, m11, m20, m21, m22)
    if p[o + 3] == 0.0:
        a0, a1, a2 = w, pp, r
    else:
        a0, a1, a2 = r, pp, w
    if t == ANGLEBOX_ABS:
        a0 = _nb_wrap(a0 - p[o + 13])
        a1 = _nb_wrap(a1 - p[o + 14])
        a2 = _nb_wrap(a2 - p[o + 15])
    return min(p[o] - abs(a0), min(p[o + 1] - abs(a1), p[o + 2] - abs(a2)))


@numba.njit(cache=True, inline="always")
def _nb_primitive_margin6(t, p, o, x0, x1, x2, x3, x4, x5):
    """Margin of one primitive at the deviation vector (x0..x5); no allocation."""
    if t == SPHERE:
        d0 = x0 - p[o + 1]
        d1 = x1 - p[o + 2]
        d2 = x2 - p[o + 3]
        return p[o] - np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if t == ELLIPSOID:
        amin = min(p[o], min(p[o + 1], p[o + 2]))
        d0 = x0 - p[o + 12]
        d1 = x1 - p[o + 13]
        d2 = x2 - p[o + 14]
        y0 = (d0 * p[o + 3] + d1 * p[o + 6] + d2 * p[o + 9]) / p[o]
        y1 = (d0 * p[o + 4] + d1 * p[o + 7] + d2 * p[o + 10]) / p[o + 1]
        y2 = (d0 * p[o + 5] + d1 * p[o + 8] + d2 * p[o + 11]) / p[o + 2]
        return amin * (1.0 - np.sqrt(y0 * y0 + y1 * y1 + y2 * y2))
    if t == CYLINDER:
        ax, rad = _nb_axial_radial(x0, x1, x2, p, o + 3)
        return min(p[o] - rad, min(ax - p[o + 1], p[o + 2] - ax))
    if t == BOX:
        d0 = x0 - p[o + 15]
        d1 = x1 - p[o + 16]
        d2 = x2 - p[o + 17]
        m = np.inf
        for j in range(3):
            y = d0 * p[o + 6 + j] + d1 * p[o + 9 + j] + d2 * p[o + 12 + j]
            m = min(m, min(y - p[o + j], p[o + 3 + j] - y))
        return m
    if t == ANGLEBOX_DEV or t == ANGLEBOX_ABS:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _nb_rotvec_to_matrix(x3, x4, x5)
        return _nb_anglebox_R(t, p, o, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    if t == CONE:
        return p[o] - _nb_tilt(x3, x4, x5, p[o + 1], p[o + 2], p[o + 3])
    if t == GEODESIC:
        th = np.sqrt(x3 * x3 + x4 * x4 + x5 * x5) % (2.0 * np.pi)
        if th > np.pi:
            th = 2.0 * np.pi - th
        return p[o] - th
    if t == COUPLED:
        ax, rad = _nb_axial_radial(x0, x1, x2, p, o + 4)
        tilt = _nb_tilt(x3, x4, x5, p[o + 4], p[o + 5], p[o + 6])
        m = p[o] * (1.0 - np.hypot(rad / p[o], tilt / p[o + 1]))
        return min(m, min(ax - p[o + 2], p[o + 3] - ax))
    return np.nan


@numba.njit(cache=True, inline="always")
def _nb_margin(codes, params, x0, x1, x2, x3, x4, x5):
    """:func:`margin_encoded` on six scalars (inlined into the kernels)."""
    m = np.inf
    n = codes[0]
    for i in range(n):
        v = _nb_primitive_margin6(codes[1 + 2 * i], params, codes[2 + 2 * i], x0, x1, x2, x3, x4, x5)
        if v < m:
            m = v
    return m


@numba.njit(cache=True, inline="always")
def _nb_contains(codes, params, x0, x1, x2, x3, x4, x5):
    """Membership with early exit, the cheap (position) primitives first."""
    n = codes[0]
    for i in range(n):
        t = codes[1 + 2 * i]
        if t <= BOX and not _nb_primitive_margin6(t, params, codes[2 + 2 * i], x0, x1, x2, x3, x4, x5) >= 0.0:
            return False
    for i in range(n):
        t = codes[1 + 2 * i]
        if t > BOX and not _nb_primitive_margin6(t, params, codes[2 + 2 * i], x0, x1, x2, x3, x4, x5) >= 0.0:
            return False
    return True


@numba.njit(cache=True)
def margin_encoded(codes, params, x6):
    """Signed margin of one deviation vector ``x6`` (6,) for an encoded domain (Numba).

    Parameters
    ----------
    codes : int64 array
        ``[n, type_0, offset_0, ...]`` from :meth:`Domain.encode`.
    params : float64 array
        Primitive parameters from :meth:`Domain.encode`.
    x6 : float64 array, shape (6,)
        ``(dp, dw)``.

    Returns
    -------
    float
        The minimum over primitives of their margins (>= 0 inside).
    """
    return _nb_margin(codes, params, x6[0], x6[1], x6[2], x6[3], x6[4], x6[5])


@numba.njit(cache=True)
def contains_encoded(codes, params, x6):
    """Membership of one deviation vector (Numba): ``margin_encoded(...) >= 0``.

    Stops at the first primitive that excludes ``x6``, testing the position primitives
    (the cheapest) first.
    """
    return _nb_contains(codes, params, x6[0], x6[1], x6[2], x6[3], x6[4], x6[5])


@numba.njit(cache=True)
def _nb_sincos_limit(d):
    """(sin d, cos d) for the test ``x sin d - |y| cos d >= 0`` of ``|atan2(y, x)| <= d``;
    any d >= pi admits every angle."""
    if d >= np.pi:
        return 0.0, -1.0
    return np.sin(d), np.cos(d)


def present_kinds(codes: np.ndarray) -> tuple[int | None, ...]:
    """The primitive-type arguments of :func:`contains_lanes_of` for an encoded domain: one per
    type in :data:`LANE_KINDS`, 1 where the domain has a primitive of that type, None where not.

    Numba drops the code of a branch that tests an argument typed None, so the Monte Carlo
    counting kernel compiles the membership of the types it meets only (the insertion domain's
    cylinder and angle box: about 2 s less of a first run than every type's)."""
    n = int(codes[0])
    have = {int(codes[1 + 2 * i]) for i in range(n)}
    return tuple(1 if k in have else None for k in LANE_KINDS)


@numba.njit(cache=True)
def contains_lanes_of(codes, params, P, F, ksph, kell, kcyl, kbox, kabd, kaba, kcone, kgeo, kcpl):
    """:func:`contains_lanes` with one argument per primitive type (the order of
    :data:`LANE_KINDS`): None compiles without that type's membership (a primitive of it
    would then be outside, never met: :func:`present_kinds` gives the arguments)."""
    L = P.shape[1]
    for g in range(3):
        for l in range(L):
            F[g, l] = True
    n = codes[0]
    for i in range(n):
        t = codes[1 + 2 * i]
        o = codes[2 + 2 * i]
        p = params
        g = _nb_group(t)
        if t == CYLINDER and kcyl is not None:
            rr = p[o] * p[o]
            lo = p[o + 1]
            hi = p[o + 2]
            a0, a1, a2 = p[o + 3], p[o + 4], p[o + 5]
            e0, e1, e2 = p[o + 6], p[o + 7], p[o + 8]
            f0, f1, f2 = p[o + 9], p[o + 10], p[o + 11]
            c0, c1, c2 = p[o + 12], p[o + 13], p[o + 14]
            for l in range(L):
                v0 = P[9, l] - c0
                v1 = P[10, l] - c1
                v2 = P[11, l] - c2
                ax = v0 * a0 + v1 * a1 + v2 * a2
                u1 = v0 * e0 + v1 * e1 + v2 * e2
                u2 = v0 * f0 + v1 * f1 + v2 * f2
                ok = (u1 * u1 + u2 * u2 <= rr) & (ax >= lo) & (ax <= hi)
                F[g, l] = F[g, l] & ok
        elif t == SPHERE and ksph is not None:
            rr = p[o] * p[o]
            c0, c1, c2 = p[o + 1], p[o + 2], p[o + 3]
            for l in range(L):
                d0 = P[9, l] - c0
                d1 = P[10, l] - c1
                d2 = P[11, l] - c2
                F[g, l] = F[g, l] & (d0 * d0 + d1 * d1 + d2 * d2 <= rr)
        elif t == ELLIPSOID and kell is not None:
            c0, c1, c2 = p[o + 12], p[o + 13], p[o + 14]
            for l in range(L):
                d0 = P[9, l] - c0
                d1 = P[10, l] - c1
                d2 = P[11, l] - c2
                y0 = (d0 * p[o + 3] + d1 * p[o + 6] + d2 * p[o + 9]) / p[o]
                y1 = (d0 * p[o + 4] + d1 * p[o + 7] + d2 * p[o + 10]) / p[o + 1]
                y2 = (d0 * p[o + 5] + d1 * p[o + 8] + d2 * p[o + 11]) / p[o + 2]
                F[g, l] = F[g, l] & (y0 * y0 + y1 * y1 + y2 * y2 <= 1.0)
        elif t == BOX and kbox is not None:
            c0, c1, c2 = p[o + 15], p[o + 16], p[o + 17]
            for l in range(L):
                d0 = P[9, l] - c0
                d1 = P[10, l] - c1
                d2 = P[11, l] - c2
                ok = True
                for j in range(3):
                    y = d0 * p[o + 6 + j] + d1 * p[o + 9 + j] + d2 * p[o + 12 + j]
                    ok = ok & (y >= p[o + j]) & (y <= p[o + 3 + j])
                F[g, l] = F[g, l] & ok
        elif t == ANGLEBOX_DEV and kabd is not None:
            if p[o + 3] == 0.0:
                sw, cw = _nb_sincos_limit(p[o])
                sr, cr = _nb_sincos_limit(p[o + 2])
            else:
                sw, cw = _nb_sincos_limit(p[o + 2])
                sr, cr = _nb_sincos_limit(p[o])
            sp, cp = _nb_sincos_limit(p[o + 1])
            for l in range(L):
                r00 = P[0, l]
                r10 = P[3, l]
                r20 = P[6, l]
                # W = atan2(r21, r22), P = atan2(-r20, hypot(r00, r10)), R = atan2(r10, r00);
                # at gimbal lock (hypot < 1e-12) W = 0 and R = atan2(-r01, r11)
                h = np.sqrt(r00 * r00 + r10 * r10)
                lock = h < 1e-12
                yw = 0.0 if lock else P[7, l]
                xw = 1.0 if lock else P[8, l]
                yr = -P[1, l] if lock else r10
                xr = P[4, l] if lock else r00
                s = min(1.0, max(-1.0, r20))
                ok = (xw * sw - abs(yw) * cw >= 0.0) & (h * sp - abs(s) * cp >= 0.0) & (xr * sr - abs(yr) * cr >= 0.0)
                F[g, l] = F[g, l] & ok
        elif t == CONE and kcone is not None:
            st, ct = _nb_sincos_limit(p[o])
            a0, a1, a2 = p[o + 1], p[o + 2], p[o + 3]
            for l in range(L):
                b0 = P[0, l] * a0 + P[1, l] * a1 + P[2, l] * a2
                b1 = P[3, l] * a0 + P[4, l] * a1 + P[5, l] * a2
                b2 = P[6, l] * a0 + P[7, l] * a1 + P[8, l] * a2
                q0 = a1 * b2 - a2 * b1
                q1 = a2 * b0 - a0 * b2
                q2 = a0 * b1 - a1 * b0
                y = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
                F[g, l] = F[g, l] & ((a0 * b0 + a1 * b1 + a2 * b2) * st - y * ct >= 0.0)
        elif t == GEODESIC and kgeo is not None:
            st, ct = _nb_sincos_limit(p[o])
            for l in range(L):
                v0 = 0.5 * (P[7, l] - P[5, l])
                v1 = 0.5 * (P[2, l] - P[6, l])
                v2 = 0.5 * (P[3, l] - P[1, l])
                y = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
                c = 0.5 * (P[0, l] + P[4, l] + P[8, l] - 1.0)
                F[g, l] = F[g, l] & (c * st - y * ct >= 0.0)
        elif t == ANGLEBOX_ABS and kaba is not None:
            for l in range(L):
                m = _nb_anglebox_R(t, p, o, P[0, l], P[1, l], P[2, l], P[3, l], P[4, l], P[5, l],
                                   P[6, l], P[7, l], P[8, l])
                F[g, l] = F[g, l] & (m >= 0.0)
        elif t == COUPLED and kcpl is not None:
            for l in range(L):
                ax, rad = _nb_axial_radial(P[9, l], P[10, l], P[11, l], p, o + 4)
                tilt = _nb_tilt_R(P[0, l], P[1, l], P[2, l], P[3, l], P[4, l], P[5, l], P[6, l], P[7, l], P[8, l],
                                  p[o + 4], p[o + 5], p[o + 6])
                m = p[o] * (1.0 - np.hypot(rad / p[o], tilt / p[o + 1]))
                F[g, l] = F[g, l] & (min(m, min(ax - p[o + 2], p[o + 3] - ax)) >= 0.0)
        else:
            for l in range(L):
                F[g, l] = False
    for l in range(L):
        F[2, l] = F[2, l] & F[0, l] & F[1, l]


@numba.njit(cache=True)
def contains_lanes(codes, params, P, F):
    """Membership of pose lanes (see the section notes), by constraint group.

    Parameters
    ----------
    codes, params : the domain's encoding.
    P : float64 (12, L)
        Rows 0-8 ``R_dev`` (row-major), rows 9-11 ``dp``, one lane per column.
    F : bool (3, L), output
        ``F[0]`` inside every position primitive, ``F[1]`` inside every orientation
        primitive, ``F[2]`` inside the whole domain (coupled primitives count only here).
        A group without primitives is all True.

    Every primitive type compiled in (:func:`contains_lanes_of` for only some).
    """
    contains_lanes_of(codes, params, P, F, 1, 1, 1, 1, 1, 1, 1, 1, 1)
