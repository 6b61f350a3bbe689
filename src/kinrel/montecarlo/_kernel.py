"""The fused exact-propagation kernel: sampling, exact FK, pose deviation, membership.

:func:`compile_problem` turns a :class:`~kinrel.reliability.Problem` into flat arrays:

* the elementary chain of ``model.chain(keep=mask)`` (mask = the error-model parameters)
  at the problem's ``q``, with every maximal run of *unperturbed* elementaries (and the
  inverse nominal pose, prepended) folded into one constant 4x4 — so the kernel applies
  only the perturbed elementaries and a few constants, and the pose it ends with is
  already ``T_nom^-1 T``: ``p`` is ``dp`` and ``R`` is ``R_dev``;
* the cosine/sine of each perturbed rotation's nominal value (the kernel rotates by the
  small deviation with a series, exact to rounding, and uses sin/cos only when the
  deviation is large);
* the error laws (codes, parameters), the means, the sparse lower Cholesky factor of the
  correlation (Gaussian copula) and the tool-frame parameter Jacobian (for the linear
  control variate);
* the domain's encoding for :func:`kinrel.domains.margin_encoded`.

Each sample's standard normals come from a counter-based stream keyed by (seed, global
sample index) (see :mod:`._special`), so every kernel gives bit-identical results for
the same seed whatever the chunking or the thread count; the Monte Carlo counts are
integers summed per 4096-sample block.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .._validation import KinrelError
from ..kinematics import fk, parameter_jacobian
from ..model import CONST, RX, RY, RZ, TX, TY, TZ
from ._special import (
    NORMAL,
    ZIG_R,
    ZIG_X,
    law_arrays,
    law_quantile,
    ndtri,
    seed_key,
    std_normal,
    stream_state,
)

BLOCK = 4096  # samples per RNG block / per count record


# ----------------------------------------------------------------------------- compile
@dataclass(frozen=True, eq=False)
class Compiled:
    """Flat arrays the kernels consume (see the module notes)."""

    kinds: np.ndarray
    vals: np.ndarray
    c0: np.ndarray
    s0: np.ndarray
    pmap: np.ndarray
    cidx: np.ndarray
    consts: np.ndarray
    means: np.ndarray
    codes: np.ndarray
    lpar: np.ndarray
    ldiag: np.ndarray
    orow: np.ndarray
    ocol: np.ndarray
    oval: np.ndarray
    nonnormal: np.ndarray
    dcodes: np.ndarray
    dparams: np.ndarray
    J: np.ndarray
    lin: tuple  # first-order domain (qM, qo, qptr, rG, rlo, rhi), see linear_domain()
    k: int
    names: tuple

    def args(self):
        """Positional arguments shared by every kernel (after the kernel's own)."""
        return (
            self.kinds, self.vals, self.c0, self.s0, self.pmap, self.cidx, self.consts,
            self.means, self.codes, self.lpar, self.ldiag, self.orow, self.ocol, self.oval, self.nonnormal,
            self.dcodes, self.dparams, self.J, *self.lin,
        )


def _elem_matrix(kind: int, v: float) -> np.ndarray:
    T = np.eye(4)
    if kind < 3:
        T[kind, 3] = v
    else:
        c, s = math.cos(v), math.sin(v)
        i, j = {RX: (1, 2), RY: (2, 0), RZ: (0, 1)}[kind]
        T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    return T


def encode_domain(domain):
    """(codes, params) of a domain, or a clear error for one without a Numba encoding."""
    enc = getattr(domain, "encode", None)
    if enc is None:
        raise KinrelError(f"domain: expected a kinrel domain with encode(), got {type(domain).__name__}")
    codes, params = enc()
    return np.ascontiguousarray(codes, dtype=np.int64), np.ascontiguousarray(params, dtype=np.float64)


def compile_errors(problem, errors=None) -> Compiled:
    """Compile ``problem`` (optionally with another error model on the same robot)."""
    errors = problem.errors if errors is None else errors
    model = errors.model
    k = errors.size
    if k == 0:
        raise KinrelError("error model: expected at least one parameter with a deviation or a mean, got none")
    pidx = errors.indices
    mask = np.zeros(len(model.parameter_names), dtype=bool)
    mask[pidx] = True
    ch = model.chain(keep=mask)
    qm = model.to_mechanical(problem.q)
    where = {int(p): j for j, p in enumerate(pidx)}
    Tnom = fk(model, problem.q, limits="ignore")
    Tinv = np.eye(4)
    Tinv[:3, :3] = Tnom[:3, :3].T
    Tinv[:3, 3] = -Tnom[:3, :3].T @ Tnom[:3, 3]
    kinds, vals, c0, s0, pmap, cidx, consts = [], [], [], [], [], [], []
    acc = Tinv.copy()
    seen = set()

    def flush():
        nonlocal acc
        if not np.array_equal(acc, np.eye(4)):
            kinds.append(CONST), vals.append(0.0), c0.append(1.0), s0.append(0.0), pmap.append(-1)
            cidx.append(len(consts)), consts.append(acc)
        acc = np.eye(4)

    for e in range(ch.size):
        kd = int(ch.kinds[e])
        v = float(ch.values[e])
        if ch.joints[e] >= 0:
            v += float(qm[ch.joints[e]])
        if kd == CONST:
            acc = acc @ ch.consts[ch.const_index[e]]
            continue
        j = where.get(int(ch.params[e]), -1)
        if j < 0:
            acc = acc @ _elem_matrix(kd, v)
            continue
        if j in seen:  # pragma: no cover - every parameter is one elementary
            raise KinrelError(f"error model: parameter {errors.names[j]!r} appears twice in the chain")
        seen.add(j)
        flush()
        kinds.append(kd), vals.append(v), c0.append(math.cos(v)), s0.append(math.sin(v)), pmap.append(j)
        cidx.append(-1)
    flush()
    missing = [errors.names[j] for j in range(k) if j not in seen]
    if missing:  # pragma: no cover
        raise KinrelError(f"error model: parameters {missing} are not in the kinematic chain")
    codes, lpar = law_arrays(errors.laws)
    L = errors.cholesky()
    L = np.where(np.abs(L) < 1e-300, 0.0, L)
    scale = np.where(codes == NORMAL, lpar[:, 0], 1.0)  # sigma on normal rows
    ldiag = np.diag(L) * scale
    orow, ocol, oval = [], [], []
    for r in range(k):
        for c in range(k):
            if c != r and L[r, c] != 0.0:
                orow.append(r), ocol.append(c), oval.append(L[r, c] * scale[r])
    nonnormal = np.flatnonzero(codes != NORMAL)
    dcodes, dparams = encode_domain(problem.domain)
    J = parameter_jacobian(model, problem.q, frame="tool")[:, pidx]
    ints = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
    return Compiled(
        ints(kinds), np.array(vals), np.array(c0), np.array(s0), ints(pmap), ints(cidx),
        np.array(consts) if consts else np.zeros((1, 4, 4)),
        np.asarray(errors.means, dtype=np.float64).copy(), codes, lpar, ldiag, ints(orow), ints(ocol),
        np.array(oval, dtype=np.float64), ints(nonnormal),
        dcodes, dparams, np.ascontiguousarray(J), linear_domain(problem.domain), k, tuple(errors.names),
    )


def linear_domain(domain) -> tuple:
    """The first-order domain of :func:`kinrel.analytic.linearize` as flat arrays.

    Quadratic blocks ``|Ah (P x - c)|^2 <= 1`` become rows ``M = Ah P`` and offsets
    ``Ah c`` (block b owns rows qptr[b]..qptr[b+1]); interval rows ``lo <= g.x <= hi``.
    This is the set whose Gaussian probability :func:`kinrel.analytic.probability`
    computes, so the control variate's expectation is known exactly. Domains without an
    analytic form give empty arrays (the control variate is then unavailable).
    """
    try:
        from ..analytic import linearize

        quads, rows = linearize(domain)
    except Exception:  # noqa: BLE001 - no analytic form (Predicate, analytic missing)
        return (np.zeros((0, 6)), np.zeros(0), np.zeros(1, dtype=np.int64), np.zeros((0, 6)), np.zeros(0), np.zeros(0))
    qM, qo, qptr = [], [], [0]
    for q in quads:
        M = np.asarray(q.Ah) @ np.asarray(q.P)
        qM.extend(M), qo.extend(np.asarray(q.Ah) @ np.asarray(q.c))
        qptr.append(len(qM))
    rG = [np.asarray(r.g, dtype=float) for r in rows]
    return (
        np.array(qM, dtype=np.float64).reshape(-1, 6), np.array(qo, dtype=np.float64), np.array(qptr, dtype=np.int64),
        np.array(rG, dtype=np.float64).reshape(-1, 6), np.array([r.lo for r in rows], dtype=np.float64),
        np.array([r.hi for r in rows], dtype=np.float64),
    )


# ----------------------------------------------------------------------------- njit core
from ..domains import margin_encoded  # noqa: E402  (the domain owner's Numba margin)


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
    for the small ``d`` (sin/cos only when |d| >= 2e-3).
    """
    r00 = 1.0
    r01 = 0.0
    r02 = 0.0
    r10 = 0.0
    r11 = 1.0
    r12 = 0.0
    r20 = 0.0
    r21 = 0.0
    r22 = 1.0
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    for t in range(kinds.shape[0]):
        kd = kinds[t]
        if kd == 6:
            ci = cidx[t]
            c00 = consts[ci, 0, 0]
            c01 = consts[ci, 0, 1]
            c02 = consts[ci, 0, 2]
            c10 = consts[ci, 1, 0]
            c11 = consts[ci, 1, 1]
            c12 = consts[ci, 1, 2]
            c20 = consts[ci, 2, 0]
            c21 = consts[ci, 2, 1]
            c22 = consts[ci, 2, 2]
            t0 = consts[ci, 0, 3]
            t1 = consts[ci, 1, 3]
            t2 = consts[ci, 2, 3]
            p0 += r00 * t0 + r01 * t1 + r02 * t2
            p1 += r10 * t0 + r11 * t1 + r12 * t2
            p2 += r20 * t0 + r21 * t1 + r22 * t2
            a0 = r00 * c00 + r01 * c10 + r02 * c20
            a1 = r00 * c01 + r01 * c11 + r02 * c21
            a2 = r00 * c02 + r01 * c12 + r02 * c22
            r00, r01, r02 = a0, a1, a2
            a0 = r10 * c00 + r11 * c10 + r12 * c20
            a1 = r10 * c01 + r11 * c11 + r12 * c21
            a2 = r10 * c02 + r11 * c12 + r12 * c22
            r10, r11, r12 = a0, a1, a2
            a0 = r20 * c00 + r21 * c10 + r22 * c20
            a1 = r20 * c01 + r21 * c11 + r22 * c21
            a2 = r20 * c02 + r21 * c12 + r22 * c22
            r20, r21, r22 = a0, a1, a2
        elif kd < 3:
            v = vals[t] + e[pmap[t]]
            if kd == 0:
                p0 += v * r00
                p1 += v * r10
                p2 += v * r20
            elif kd == 1:
                p0 += v * r01
                p1 += v * r11
                p2 += v * r21
            else:
                p0 += v * r02
                p1 += v * r12
                p2 += v * r22
        else:
            d = e[pmap[t]]
            if abs(d) < 2e-3:  # series: truncation below d^8/8! (relative), i.e. rounding
                d2 = d * d
                cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
                sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))))
            else:
                cd = math.cos(d)
                sd = math.sin(d)
            c = c0[t] * cd - s0[t] * sd
            s = s0[t] * cd + c0[t] * sd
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
def _deviation(R, p, x):
    """x = (dp, log(R_dev)) (rotation vector, robust near 0 and near pi)."""
    x[0] = p[0]
    x[1] = p[1]
    x[2] = p[2]
    v0 = 0.5 * (R[2, 1] - R[1, 2])
    v1 = 0.5 * (R[0, 2] - R[2, 0])
    v2 = 0.5 * (R[1, 0] - R[0, 1])
    s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    if c > -0.9:
        if s < 1e-4 and c > 0.0:
            s2 = s * s
            f = 1.0 + s2 * (1.0 / 6.0 + s2 * (3.0 / 40.0))  # asin(s)/s
        else:
            f = math.atan2(s, c) / s if s > 0.0 else 1.0
        x[3] = f * v0
        x[4] = f * v1
        x[5] = f * v2
    else:  # near pi: axis from the symmetric part B = (1 - c) a a^T
        th = math.atan2(s, c)
        om = 1.0 - c
        b00 = R[0, 0] - c
        b11 = R[1, 1] - c
        b22 = R[2, 2] - c
        if b00 >= b11 and b00 >= b22:
            a0 = math.sqrt(max(b00 / om, 0.0))
            a1 = 0.5 * (R[0, 1] + R[1, 0]) / (om * a0)
            a2 = 0.5 * (R[0, 2] + R[2, 0]) / (om * a0)
        elif b11 >= b22:
            a1 = math.sqrt(max(b11 / om, 0.0))
            a0 = 0.5 * (R[0, 1] + R[1, 0]) / (om * a1)
            a2 = 0.5 * (R[1, 2] + R[2, 1]) / (om * a1)
        else:
            a2 = math.sqrt(max(b22 / om, 0.0))
            a0 = 0.5 * (R[0, 2] + R[2, 0]) / (om * a2)
            a1 = 0.5 * (R[1, 2] + R[2, 1]) / (om * a2)
        n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        sg = 1.0 if a0 * v0 + a1 * v1 + a2 * v2 >= 0.0 else -1.0
        x[3] = sg * th * a0 / n
        x[4] = sg * th * a1 / n
        x[5] = sg * th * a2 / n


@nb.njit(cache=True, inline="always")
def _linear(J, e, x):
    for r in range(6):
        s = 0.0
        for j in range(e.shape[0]):
            s += J[r, j] * e[j]
        x[r] = s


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


@nb.njit(cache=True, parallel=True)
def _mc_counts(key, start, n, do_lin, zx, zr, kinds, vals, c0, s0, pmap, cidx, consts,
               means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi, out):
    """Counts per 4096-block of samples start..start+n-1: (inside, lin inside, both, n)."""
    k = means.shape[0]
    nblk = (n + 4095) // 4096
    for b in nb.prange(nblk):
        z = np.empty(k)
        e = np.empty(k)
        R = np.empty((3, 3))
        p = np.empty(3)
        x = np.empty(6)
        xl = np.empty(6)
        i0 = b * 4096
        i1 = min(n, i0 + 4096)
        ny = 0
        nc = 0
        nyc = 0
        for i in range(i0, i1):
            st = stream_state(key, start + i)
            for j in range(k):
                st, zz = std_normal(st, zx, zr)
                z[j] = zz
            _params_from_z(z, e, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, p)
            _deviation(R, p, x)
            yin = margin_encoded(dcodes, dparams, x) >= 0.0
            if yin:
                ny += 1
            if do_lin:
                _linear(J, e, xl)
                if _linear_margin(xl, qM, qo, qptr, rG, rlo, rhi) >= 0.0:
                    nc += 1
                    if yin:
                        nyc += 1
        out[b, 0] = ny
        out[b, 1] = nc
        out[b, 2] = nyc
        out[b, 3] = i1 - i0


@nb.njit(cache=True, parallel=True)
def _eval_points(Z, uniform, do_lin, kinds, vals, c0, s0, pmap, cidx, consts,
                 means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi, out_m, out_ml):
    """Margins of the exact (and linear) pose at given points: independent standard
    normals Z (n, k), or uniforms when ``uniform`` (mapped by the inverse normal CDF)."""
    n, k = Z.shape
    nblk = (n + 1023) // 1024
    for b in nb.prange(nblk):
        z = np.empty(k)
        e = np.empty(k)
        R = np.empty((3, 3))
        p = np.empty(3)
        x = np.empty(6)
        for i in range(b * 1024, min(n, b * 1024 + 1024)):
            for j in range(k):
                z[j] = ndtri(Z[i, j]) if uniform else Z[i, j]
            _params_from_z(z, e, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, p)
            _deviation(R, p, x)
            out_m[i] = margin_encoded(dcodes, dparams, x)
            if do_lin:
                _linear(J, e, x)
                out_ml[i] = _linear_margin(x, qM, qo, qptr, rG, rlo, rhi)


@nb.njit(cache=True, parallel=True)
def _dev_samples(key, start, zx, zr, kinds, vals, c0, s0, pmap, cidx, consts,
                 means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi, X, E, inside):
    """Deviation vectors X (n, 6), parameters E (n, k) and membership of samples start.."""
    n = X.shape[0]
    k = means.shape[0]
    nblk = (n + 4095) // 4096
    for b in nb.prange(nblk):
        z = np.empty(k)
        e = np.empty(k)
        R = np.empty((3, 3))
        p = np.empty(3)
        x = np.empty(6)
        for i in range(b * 4096, min(n, b * 4096 + 4096)):
            st = stream_state(key, start + i)
            for j in range(k):
                st, zz = std_normal(st, zx, zr)
                z[j] = zz
            _params_from_z(z, e, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
            _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, p)
            _deviation(R, p, x)
            inside[i] = margin_encoded(dcodes, dparams, x) >= 0.0
            for r in range(6):
                X[i, r] = x[r]
            for j in range(k):
                E[i, j] = e[j]


# ----------------------------------------------------------------------------- Python API
def count_inside(cp: Compiled, key, start: int, n: int, *, linear: bool = False) -> np.ndarray:
    """Per-block integer counts (nblocks, 4): exact inside, linear inside, both, samples."""
    if start % BLOCK:
        raise ValueError("start must be a multiple of the block size")
    out = np.zeros(((n + BLOCK - 1) // BLOCK, 4), dtype=np.int64)
    if n > 0:
        _mc_counts(np.uint64(key), np.int64(start), np.int64(n), bool(linear), ZIG_X, ZIG_R, *cp.args(), out)
    return out


def margins(cp: Compiled, Z: np.ndarray, *, uniform: bool = False, linear: bool = False):
    """Exact (and, with ``linear``, first-order) margins at points Z (n, k)."""
    Z = np.ascontiguousarray(Z, dtype=np.float64)
    if Z.ndim != 2 or Z.shape[1] != cp.k:
        raise KinrelError(f"points: expected shape (n, {cp.k}), got {Z.shape}")
    m = np.empty(Z.shape[0])
    ml = np.empty(Z.shape[0] if linear else 0)
    if Z.shape[0]:
        _eval_points(Z, bool(uniform), bool(linear), *cp.args(), m, ml if linear else np.empty(1))
    return (m, ml) if linear else m


def sample_deviations(problem, n: int, seed=None, *, errors=None, return_parameters: bool = False):
    """Exact pose-deviation samples (pose cloud) of a problem.

    Parameters
    ----------
    problem : Problem
    n : int
        Number of samples (> 0).
    seed : int or None
        The same seed gives the same samples as the ``mc`` estimator's first ``n``.
    errors : ErrorModel, optional
        Another error model on the same robot (e.g. ``problem.errors.subset(...)``).
    return_parameters : bool
        Also return the sampled parameter values (n, k) (SI, model parameter order).

    Returns
    -------
    x : (n, 6) float
        Deviation vectors ``(dp, dw)`` in the nominal tool frame.
    inside : (n,) bool
        Membership in the problem's domain.
    params : (n, k) float, only with ``return_parameters``
    """
    from .._validation import check_positive

    if isinstance(n, bool) or int(check_positive(n, "n")) != n:
        raise KinrelError(f"n: expected a positive integer, got {n!r}")
    n = int(n)
    cp = compile_errors(problem, errors)
    key, _ = seed_key(seed)
    X = np.empty((n, 6))
    E = np.empty((n, cp.k))
    inside = np.empty(n, dtype=np.bool_)
    _dev_samples(np.uint64(key), np.int64(0), ZIG_X, ZIG_R, *cp.args(), X, E, inside)
    return (X, inside, E) if return_parameters else (X, inside)
