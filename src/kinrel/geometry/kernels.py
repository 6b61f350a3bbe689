"""Numba kernels of the elementary chain: its operations, FK and Jacobians.

The chain operations (one pose in twelve scalars: :func:`times_const`, :func:`times_rot`,
:func:`times_trans`; :data:`LANES` poses at once in a (12, LANES) array: :func:`lane_set`,
:func:`lane_const`, :func:`lane_rotate`) are the arithmetic of the product R <- R E,
p <- p + R t elementary by elementary, in one order; the FK and Jacobian kernels here and
the Monte Carlo kernels (:mod:`kinrel.reliability.montecarlo.kernels`) are written with
them, so a pose has the same bits whichever computes it. The kernels take a chain's arrays
(:class:`~kinrel.geometry.model.Chain`) and joint angles (below); their Python entry points
are in :mod:`kinrel.geometry.kinematics`.

* :func:`_fk_block`, :func:`fk_parallel`, :func:`fk_poses` — batched FK (lane groups, one pose
  at a time for the rest; :func:`fk_poses` one pose at a time only);
* :func:`_jac_block`, :func:`jac_parallel` — the geometric and the parameter Jacobian (exact,
  on the chain).

Each kernel takes joint angles with the coupling rows of :func:`_user_block` (the identity for
mechanical angles) and converts and checks them as it computes (one compiled call validates and
computes a small batch: the one-pose latency); the cosines and sines of the joints come from
:func:`kinrel._numba.trig.sincos_lanes`, all joints of a pose or a lane group in one vectorised loop.
"""
from __future__ import annotations

import numpy as np

from kinrel._numba.jit import njit, prange
from kinrel._numba.trig import sincos, sincos_lanes

# Every elementary is applied with the operations (in the order) of the elementary-by-
# elementary product R <- R E, p <- p + R t: one pose in twelve scalars (registers), or
# LANES poses at once in a (12, LANES) array (the batched FK); the cosine/sine of a rotation
# that no joint drives is computed once per call instead of once per pose. One pose, lane
# groups, serial and parallel kernels give bitwise-identical poses.

#: Poses per lane group of the batched FK (and samples per lane group of the Monte Carlo kernels).
LANES = 64


def free_trig(kinds: np.ndarray, values: np.ndarray, joints: np.ndarray, plus_zero: bool) -> tuple[np.ndarray, np.ndarray]:
    """(cs, sn) (E,): cos/sin of every rotation elementary no joint drives (zero elsewhere), at
    ``values[e] + 0.0`` (the FK's value, ``plus_zero``) or ``values[e]`` (the Jacobian's: the two
    differ for -0.0 only), by :func:`sincos` (the kernels' bits).

    Python, once per model and chain: a few calls of the compiled sincos, where a kernel of its
    own cost a third of a second of every first run.
    """
    cs = np.zeros(kinds.shape[0])
    sn = np.zeros(kinds.shape[0])
    for e in np.flatnonzero((kinds >= 3) & (kinds < 6) & (joints < 0)).tolist():
        v = float(values[e])
        cs[e], sn[e] = sincos(v + 0.0 if plus_zero else v)
    return cs, sn


@njit(cache=True)
def _all_true(ok):
    """Whether every entry of the bool array ok is True (the blocks' checks)."""
    for b in range(ok.shape[0]):
        if not ok[b]:
            return False
    return True


@njit(cache=True, inline="always")
def times_rot(kd, c, s, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """R <- R Rot_kd(angle) (kd = RX, RY, RZ) from the angle's cosine c and sine s."""
    if kd == 3:  # columns 1, 2
        a0 = r01 * c + r02 * s
        r02 = r02 * c - r01 * s
        r01 = a0
        a1 = r11 * c + r12 * s
        r12 = r12 * c - r11 * s
        r11 = a1
        a2 = r21 * c + r22 * s
        r22 = r22 * c - r21 * s
        r21 = a2
    elif kd == 4:  # columns 2, 0
        a0 = r02 * c + r00 * s
        r00 = r00 * c - r02 * s
        r02 = a0
        a1 = r12 * c + r10 * s
        r10 = r10 * c - r12 * s
        r12 = a1
        a2 = r22 * c + r20 * s
        r20 = r20 * c - r22 * s
        r22 = a2
    else:  # columns 0, 1
        a0 = r00 * c + r01 * s
        r01 = r01 * c - r00 * s
        r00 = a0
        a1 = r10 * c + r11 * s
        r11 = r11 * c - r10 * s
        r10 = a1
        a2 = r20 * c + r21 * s
        r21 = r21 * c - r20 * s
        r20 = a2
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@njit(cache=True, inline="always")
def times_trans(kd, v, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2):
    """p + v R[:, kd]: the position after a translation by v along axis kd (TX, TY, TZ)."""
    if kd == 0:
        return p0 + v * r00, p1 + v * r10, p2 + v * r20
    if kd == 1:
        return p0 + v * r01, p1 + v * r11, p2 + v * r21
    return p0 + v * r02, p1 + v * r12, p2 + v * r22


#: The identity pose as the twelve scalars (R row-major, p) of the chain operations.
IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _const_entries(consts, ci):
    """The rotation (row-major) and translation entries of the constant ``consts[ci]`` (4, 4)."""
    return (consts[ci, 0, 0], consts[ci, 0, 1], consts[ci, 0, 2], consts[ci, 1, 0], consts[ci, 1, 1], consts[ci, 1, 2],
            consts[ci, 2, 0], consts[ci, 2, 1], consts[ci, 2, 2], consts[ci, 0, 3], consts[ci, 1, 3], consts[ci, 2, 3])


@njit(cache=True, inline="always")
def times_entries(c00, c01, c02, c10, c11, c12, c20, c21, c22, t0, t1, t2,
                  r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2):
    """(R C_R, p + R C_t): the pose (R row-major, p) times the constant of rotation entries
    c00 .. c22 (row-major) and translation t0, t1, t2 (scalars only: no array reaches an inlined
    call in a loop, whose reference counting would cost more than the arithmetic)."""
    return (r00 * c00 + r01 * c10 + r02 * c20, r00 * c01 + r01 * c11 + r02 * c21, r00 * c02 + r01 * c12 + r02 * c22,
            r10 * c00 + r11 * c10 + r12 * c20, r10 * c01 + r11 * c11 + r12 * c21, r10 * c02 + r11 * c12 + r12 * c22,
            r20 * c00 + r21 * c10 + r22 * c20, r20 * c01 + r21 * c11 + r22 * c21, r20 * c02 + r21 * c12 + r22 * c22,
            p0 + (r00 * t0 + r01 * t1 + r02 * t2), p1 + (r10 * t0 + r11 * t1 + r12 * t2),
            p2 + (r20 * t0 + r21 * t1 + r22 * t2))


@njit(cache=True, inline="always")
def times_const(consts, ci, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2):
    """(R C_R, p + R C_t): the pose (R row-major, p) times the constant ``consts[ci]`` (4, 4)."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22, t0, t1, t2 = _const_entries(consts, ci)
    return times_entries(c00, c01, c02, c10, c11, c12, c20, c21, c22, t0, t1, t2,
                         r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)


@njit(cache=True, inline="always")
def lane_set(P, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2):
    """P (12, LANES) <- the pose (R row-major, p) on every lane (rows 0-8 R, 9-11 p)."""
    for l in range(LANES):
        P[0, l] = r00
        P[1, l] = r01
        P[2, l] = r02
        P[3, l] = r10
        P[4, l] = r11
        P[5, l] = r12
        P[6, l] = r20
        P[7, l] = r21
        P[8, l] = r22
        P[9, l] = p0
        P[10, l] = p1
        P[11, l] = p2


@njit(cache=True, inline="always")
def lane_const(P, consts, ci):
    """:func:`times_const` on every lane of P (12, LANES), the entries written out (they vectorise)."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22, t0, t1, t2 = _const_entries(consts, ci)
    for l in range(LANES):
        r00 = P[0, l]
        r01 = P[1, l]
        r02 = P[2, l]
        r10 = P[3, l]
        r11 = P[4, l]
        r12 = P[5, l]
        r20 = P[6, l]
        r21 = P[7, l]
        r22 = P[8, l]
        P[9, l] += r00 * t0 + r01 * t1 + r02 * t2
        P[10, l] += r10 * t0 + r11 * t1 + r12 * t2
        P[11, l] += r20 * t0 + r21 * t1 + r22 * t2
        P[0, l] = r00 * c00 + r01 * c10 + r02 * c20
        P[1, l] = r00 * c01 + r01 * c11 + r02 * c21
        P[2, l] = r00 * c02 + r01 * c12 + r02 * c22
        P[3, l] = r10 * c00 + r11 * c10 + r12 * c20
        P[4, l] = r10 * c01 + r11 * c11 + r12 * c21
        P[5, l] = r10 * c02 + r11 * c12 + r12 * c22
        P[6, l] = r20 * c00 + r21 * c10 + r22 * c20
        P[7, l] = r20 * c01 + r21 * c11 + r22 * c21
        P[8, l] = r20 * c02 + r21 * c12 + r22 * c22


@njit(cache=True, inline="always")
def lane_rotate(P, kd, C, S):
    """:func:`times_rot` on every lane of P (12, LANES), lane l by the cosine C[l] and sine S[l]."""
    ci = (kd - 2) % 3  # the columns (ci, cj) of times_rot: x (3): 1, 2; y (4): 2, 0; z (5): 0, 1
    cj = (kd - 1) % 3
    for row in range(0, 9, 3):
        a = row + ci
        b = row + cj
        for l in range(LANES):
            c = C[l]
            s = S[l]
            pa = P[a, l]
            pb = P[b, l]
            P[a, l] = pa * c + pb * s
            P[b, l] = pb * c - pa * s


@njit(cache=True, inline="always")
def _forward(k, kinds, values, joints, cidx, consts, cs, sn, qm, F, store):
    """The pose (R row-major, p) of pose ``k`` (mechanical angles qm[k]), elementary by elementary:
    a joint adds its angle to the value, a free translation's value is ``values[e] + 0.0`` (no
    -0.0); a free rotation's cosine and sine are cs[e], sn[e] (:func:`free_trig`), a joint's
    :func:`sincos`. With ``store``, F[e] (12,) is the frame before elementary e.

    The arrays are read here, in the loop, and only scalars go to the inlined chain operations:
    an array passed to an inlined call in the loop cost reference counting (atomic operations)
    at every elementary, some fifty times the arithmetic.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = IDENTITY
    for e in range(kinds.shape[0]):
        if store:
            F[e, 0] = r00
            F[e, 1] = r01
            F[e, 2] = r02
            F[e, 3] = r10
            F[e, 4] = r11
            F[e, 5] = r12
            F[e, 6] = r20
            F[e, 7] = r21
            F[e, 8] = r22
            F[e, 9] = p0
            F[e, 10] = p1
            F[e, 11] = p2
        kd = kinds[e]
        j = joints[e]
        if kd == 6:
            ci = cidx[e]
            r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = times_entries(
                consts[ci, 0, 0], consts[ci, 0, 1], consts[ci, 0, 2], consts[ci, 1, 0], consts[ci, 1, 1], consts[ci, 1, 2],
                consts[ci, 2, 0], consts[ci, 2, 1], consts[ci, 2, 2], consts[ci, 0, 3], consts[ci, 1, 3], consts[ci, 2, 3],
                r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
        elif kd < 3:
            v = values[e] + qm[k, j] if j >= 0 else values[e] + 0.0
            p0, p1, p2 = times_trans(kd, v, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
        else:
            if j >= 0:
                c, s = sincos(values[e] + qm[k, j])
            else:
                c = cs[e]
                s = sn[e]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = times_rot(kd, c, s, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    return r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2


@njit(cache=True, inline="always")
def _fk_pose(k, kinds, values, joints, cidx, consts, cs, sn, qm, out):
    """out[k] = FK of pose ``k`` (mechanical angles qm[k]); cs/sn from :func:`free_trig`."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = _forward(
        k, kinds, values, joints, cidx, consts, cs, sn, qm, out[k], False)
    _store_pose(out, k, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)


@njit(cache=True, inline="always")
def _store_pose(out, k, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2):
    """out[k] (4, 4) = the pose (R row-major, p)."""
    out[k, 0, 0] = r00
    out[k, 0, 1] = r01
    out[k, 0, 2] = r02
    out[k, 0, 3] = p0
    out[k, 1, 0] = r10
    out[k, 1, 1] = r11
    out[k, 1, 2] = r12
    out[k, 1, 3] = p1
    out[k, 2, 0] = r20
    out[k, 2, 1] = r21
    out[k, 2, 2] = r22
    out[k, 2, 3] = p2
    out[k, 3, 0] = 0.0
    out[k, 3, 1] = 0.0
    out[k, 3, 2] = 0.0
    out[k, 3, 3] = 1.0


_BLOCK = 512  # poses per parallel work item of the FK kernel


@njit(cache=True, inline="always")
def _fk_lanes(g0, kinds, values, joints, cidx, consts, cs, sn, rj, qm, out, P, C, S, XL, CL, SL):
    """out[g0 .. g0 + LANES - 1] = FK of LANES poses at once (each lane the operations of
    :func:`_fk_pose`): the cosine and sine of every joint angle of every lane first, in one
    vectorised :func:`sincos_lanes` over the (R, LANES) angles XL (into CL, SL), then every
    elementary as one short loop over the lanes, which the compiler vectorises too.
    P (12, LANES), C and S (LANES,), XL, CL, SL (R, LANES) are scratch; rj (R,): the elementaries
    that are rotations driven by a joint, in chain order."""
    L = LANES
    R = rj.shape[0]
    for i in range(R):
        e = rj[i]
        j = joints[e]
        v0 = values[e]
        for l in range(L):
            XL[i, l] = v0 + qm[g0 + l, j]
    sincos_lanes(XL.reshape(R * L), CL.reshape(R * L), SL.reshape(R * L))
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = IDENTITY
    lane_set(P, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
    i = 0
    for e in range(kinds.shape[0]):
        kd = kinds[e]
        j = joints[e]
        if kd == 6:
            lane_const(P, consts, cidx[e])
        elif kd < 3:
            if j >= 0:
                for l in range(L):
                    C[l] = values[e] + qm[g0 + l, j]
            else:
                for l in range(L):
                    C[l] = values[e] + 0.0
            for l in range(L):
                v = C[l]
                P[9, l] += v * P[kd, l]
                P[10, l] += v * P[3 + kd, l]
                P[11, l] += v * P[6 + kd, l]
        elif j >= 0:
            lane_rotate(P, kd, CL[i], SL[i])
            i += 1
        else:
            for l in range(L):
                C[l] = cs[e]
                S[l] = sn[e]
            lane_rotate(P, kd, C, S)
    for l in range(L):
        k = g0 + l
        out[k, 0, 0] = P[0, l]
        out[k, 0, 1] = P[1, l]
        out[k, 0, 2] = P[2, l]
        out[k, 0, 3] = P[9, l]
        out[k, 1, 0] = P[3, l]
        out[k, 1, 1] = P[4, l]
        out[k, 1, 2] = P[5, l]
        out[k, 1, 3] = P[10, l]
        out[k, 2, 0] = P[6, l]
        out[k, 2, 1] = P[7, l]
        out[k, 2, 2] = P[8, l]
        out[k, 2, 3] = P[11, l]
        out[k, 3, 0] = 0.0
        out[k, 3, 1] = 0.0
        out[k, 3, 2] = 0.0
        out[k, 3, 3] = 1.0


@njit(cache=True, inline="always")
def _fk_range(k0, k1, kinds, values, joints, cidx, consts, cs, sn, rj, qm, out):
    """FK of poses k0 .. k1 - 1: whole lane groups by :func:`_fk_lanes`, the rest one by one
    (cs/sn from :func:`free_trig`, rj as in :func:`_fk_lanes`)."""
    R = rj.shape[0]
    P = np.empty((12, LANES))
    C = np.empty(LANES)
    S = np.empty(LANES)
    k = k0
    if k + LANES <= k1:
        XL = np.empty((R, LANES))
        CL = np.empty((R, LANES))
        SL = np.empty((R, LANES))
        while k + LANES <= k1:
            _fk_lanes(k, kinds, values, joints, cidx, consts, cs, sn, rj, qm, out, P, C, S, XL, CL, SL)
            k += LANES
    for kk in range(k, k1):
        _fk_pose(kk, kinds, values, joints, cidx, consts, cs, sn, qm, out)


@njit(cache=True)
def _user_block(q, k0, k1, ci, cv, limits, check, Qb):
    """Qb[k - k0] = the mechanical angles of the joint angles q[k], k0 <= k < k1, by the coupling's
    rows: ``Qb[., j] = q[., ci[j, 0]] cv[j, 0] (+ q[., ci[j, 1]] cv[j, 1] when ci[j, 1] >= 0)``.

    With coefficients +-1 (:func:`kinrel.geometry.kinematics.coupling_rows`) that is the product ``q @ coupling.T`` to the
    bit (one rounding, in any order); the identity rows copy mechanical angles. False (stop) at
    the first pose that :meth:`RobotModel.check_joints` would not take without a word: with
    ``check >= 1`` a joint angle that is not finite, with ``check == 2`` also a mechanical angle
    outside ``limits`` (n, 2) by more than 1e-12.
    """
    n = Qb.shape[1]
    for k in range(k0, k1):
        if check >= 1:
            for j in range(q.shape[1]):
                if not np.isfinite(q[k, j]):
                    return False
        for j in range(n):
            v = q[k, ci[j, 0]] * cv[j, 0]
            i1 = ci[j, 1]
            if i1 >= 0:
                v += q[k, i1] * cv[j, 1]
            if check == 2 and (v < limits[j, 0] - 1e-12 or v > limits[j, 1] + 1e-12):
                return False
            Qb[k - k0, j] = v
    return True


@njit(cache=True)
def _fk_block(k0, k1, ints, floats, consts, rj, q, ci, cv, limits, check, out):
    """FK of poses k0 .. k1 - 1 of joint angles q (converted and checked by :func:`_user_block`;
    False, nothing computed, if refused): the serial kernel (k0, k1 = 0, N), and one compiled
    copy of the lane code, which the parallel kernel calls per block."""
    Qb = np.empty((k1 - k0, ci.shape[0]))
    if not _user_block(q, k0, k1, ci, cv, limits, check, Qb):
        return False
    _fk_range(0, k1 - k0, ints[0], floats[0], ints[1], ints[2], consts, floats[1], floats[2], rj, Qb, out[k0:k1])
    return True


# The serial kernels are the blocks' functions themselves (:func:`_fk_block`, :func:`_jac_block`,
# called with the whole range ``0, N``) and the parallel ones loop over blocks of them: one
# compiled copy of the block code each (a function around it, serial, compiled it once more).
# Every kernel takes the chain's arrays packed, gathered once per model by the caller
# (:mod:`kinrel.geometry.kinematics`): ``ints`` (kinds, joints, cidx; the Jacobian's kinds,
# joints, params, cidx) and ``floats`` (values and the cosines and sines cs, sn of its free
# rotations, :func:`free_trig`), one row each, consts and, for the FK, its joint rotations rj
# (a call from Python pays Numba's dispatch per argument, some 60 ns: five arrays fewer took a
# fifth off a one-pose call); then joint angles q (N, n) and the coupling rows
# (ci, cv) of :func:`_user_block`, which it converts and checks (``check``: 0 nothing, 1 finite,
# 2 finite and inside ``limits``) block by block as it computes, and returns whether all passed
# (the caller then reports what did not).
@njit(cache=True, parallel=True)
def fk_parallel(ints, floats, consts, rj, q, ci, cv, limits, check, out):
    """FK of joint angles q (N, n) into out (N, 4, 4), blocks of :data:`_BLOCK` poses in parallel."""
    N = q.shape[0]
    nblk = (N + _BLOCK - 1) // _BLOCK
    ok = np.ones(nblk, np.bool_)
    for b in prange(nblk):
        ok[b] = _fk_block(b * _BLOCK, min(N, (b + 1) * _BLOCK), ints, floats, consts, rj, q, ci, cv, limits, check, out)
    return _all_true(ok)


@njit(cache=True)
def fk_poses(ints, floats, consts, rj, q, ci, cv, limits, check, out):
    """FK pose by pose, without lane groups (``rj`` unused): for a few poses, which then do not
    pay the lane code's compilation (seconds on a first run) for nothing."""
    Qb = np.empty((q.shape[0], ci.shape[0]))
    if not _user_block(q, np.int64(0), q.shape[0], ci, cv, limits, check, Qb):  # int64, not a literal 0: _jac_block's signature
        return False
    kinds, joints, cidx = ints[0], ints[1], ints[2]
    values, cs, sn = floats[0], floats[1], floats[2]
    for k in range(q.shape[0]):
        _fk_pose(k, kinds, values, joints, cidx, consts, cs, sn, Qb, out)
    return True


@njit(cache=True)
def _jac_pose(k, kinds, values, joints, params, cidx, consts, cs, sn, qm, tool_frame, F, Jq, Jp, T):
    """Geometric (mechanical joints) and parameter Jacobians of pose ``k``, world or tool frame,
    and the pose itself in T[k] when T is not empty.

    An ordinary call of :func:`_jac_block` (a pose's work is some thousand flops, the call's
    reference counting a few dozen): inlined, Numba copied and typed its IR again, some tenths
    of a second of every first run.

    ``F`` (E, 12) is scratch: the frame (R row-major, p) before each elementary. Rotation
    elementaries no joint drives take their cosine/sine from ``cs``/``sn`` (value ``values[e]``).
    """
    E = kinds.shape[0]
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = _forward(
        k, kinds, values, joints, cidx, consts, cs, sn, qm, F, True)
    if T.shape[0] > 0:
        _store_pose(T, k, r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2)
    for e in range(E):
        kd = kinds[e]
        if kd == 6:
            continue
        ax = kd % 3
        u0 = F[e, ax]
        u1 = F[e, 3 + ax]
        u2 = F[e, 6 + ax]
        if kd < 3:
            l0 = u0
            l1 = u1
            l2 = u2
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
        else:
            d0 = p0 - F[e, 9]
            d1 = p1 - F[e, 10]
            d2 = p2 - F[e, 11]
            l0 = u1 * d2 - u2 * d1
            l1 = u2 * d0 - u0 * d2
            l2 = u0 * d1 - u1 * d0
            w0 = u0
            w1 = u1
            w2 = u2
        if tool_frame:
            l0, l1, l2 = (r00 * l0 + r10 * l1 + r20 * l2, r01 * l0 + r11 * l1 + r21 * l2,
                          r02 * l0 + r12 * l1 + r22 * l2)
            w0, w1, w2 = (r00 * w0 + r10 * w1 + r20 * w2, r01 * w0 + r11 * w1 + r21 * w2,
                          r02 * w0 + r12 * w1 + r22 * w2)
        c = params[e]
        if c >= 0:
            Jp[k, 0, c] += l0
            Jp[k, 1, c] += l1
            Jp[k, 2, c] += l2
            Jp[k, 3, c] += w0
            Jp[k, 4, c] += w1
            Jp[k, 5, c] += w2
        c = joints[e]
        if c >= 0:
            Jq[k, 0, c] += l0
            Jq[k, 1, c] += l1
            Jq[k, 2, c] += l2
            Jq[k, 3, c] += w0
            Jq[k, 4, c] += w1
            Jq[k, 5, c] += w2


@njit(cache=True)
def _jac_user(Jq, coupling):
    """Jq (N, 6, n) <- Jq @ coupling: the geometric Jacobians with respect to the user joints
    (chain rule through q_mech = coupling @ q_user), each sum over the non-zero entries of a
    column in order (nothing to do for the identity)."""
    n = coupling.shape[0]
    nz = np.zeros(n, np.int64)  # column i: its non-zero rows rows[i, :nz[i]] and values
    rows = np.empty((n, n), np.int64)
    vals = np.empty((n, n))
    identity = True
    for i in range(n):
        for j in range(n):
            c = coupling[j, i]
            if c != 0.0:
                rows[i, nz[i]] = j
                vals[i, nz[i]] = c
                nz[i] += 1
                if j != i or c != 1.0:
                    identity = False
    if identity:
        return
    T = np.empty(n)
    for k in range(Jq.shape[0]):
        for r in range(6):
            for j in range(n):
                T[j] = Jq[k, r, j]
            for i in range(n):
                acc = 0.0
                for t in range(nz[i]):
                    acc += T[rows[i, t]] * vals[i, t]
                Jq[k, r, i] = acc


@njit(cache=True)
def _jac_block(k0, k1, ints, floats, consts, q, ci, cv, limits, check, coupling, tool_frame, Jq, Jp, T):
    """Both Jacobians of poses k0 .. k1 - 1 of joint angles q (as :func:`_fk_block`), Jq with
    respect to the user joints, and their poses in T (N, 4, 4) unless T is empty (0, 4, 4): the
    serial kernel (0, N), and the parallel kernel's block."""
    Qb = np.empty((k1 - k0, ci.shape[0]))
    if not _user_block(q, k0, k1, ci, cv, limits, check, Qb):
        return False
    kinds, joints, params, cidx = ints[0], ints[1], ints[2], ints[3]
    values, cs, sn = floats[0], floats[1], floats[2]
    F = np.empty((kinds.shape[0], 12))
    Jqb = Jq[k0:k1]
    Jpb = Jp[k0:k1]
    Tb = T[k0:k1] if T.shape[0] > 0 else T
    for k in range(k1 - k0):
        _jac_pose(k, kinds, values, joints, params, cidx, consts, cs, sn, Qb, tool_frame, F, Jqb, Jpb, Tb)
    _jac_user(Jqb, coupling)
    return True


@njit(cache=True, parallel=True)
def jac_parallel(ints, floats, consts, q, ci, cv, limits, check, coupling, tool_frame, Jq, Jp, T):
    """Both Jacobians of joint angles q (as :func:`fk_parallel`); Jq with respect to the user
    joints; the poses in T unless it is empty."""
    N = q.shape[0]
    nblk = (N + _BLOCK - 1) // _BLOCK
    ok = np.ones(nblk, np.bool_)
    for b in prange(nblk):
        ok[b] = _jac_block(b * _BLOCK, min(N, (b + 1) * _BLOCK), ints, floats, consts, q, ci, cv, limits, check, coupling,
                           tool_frame, Jq, Jp, T)
    return _all_true(ok)
