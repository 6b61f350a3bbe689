"""The intersection engine: the probability of several first-order constraints at once.

Given the blocks of :func:`~kinrel.reliability.analytic.linearise.linearize` and the moments
``N(mu, S)`` of the deviation, :func:`engine` computes each constraint's marginal
probability, drops the negligible ones (their failure probabilities together below
``DROP_RTOL`` of the largest, the bound added to the error), and integrates the rest with
the kernel that fits: generalised chi-square (one block), chord quadrature (a disc and one
row), iterated Gauss-Legendre (rank <= 3, at most one rank-1 block) or Genz's sequential
conditioning on a randomised lattice (anything else). :func:`build_levels` is the
conditioning of the kept constraints into independent levels (see
:mod:`kinrel.reliability.analytic.kernels`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.reliability.analytic.kernels import (
    ABS_TOL,
    DROP_RTOL,
    RANK_TOL,
    chord_levels,
    gchi2_adapt,
    pdiff,
    pout,
    seq_gl,
    seq_qmc,
)
from kinrel.reliability.analytic.linearise import Quad, Row
from kinrel.reliability.analytic.rules import CHORD_SIZES, SEQ_SIZES, gauss_legendre, gl_levels, sphere_levels

__all__ = ["quad_marginal", "row_moments", "moments", "marginals", "engine", "build_levels", "chord_args"]

#: (inside, outside, error) of one constraint alone, keyed by ``id(constraint)``.
Marginals = dict[int, tuple[float, float, float]]
#: A constraint's marginal form, keyed by ``id(constraint)``: (lam, delta, t, parts) of a
#: block (:func:`quad_marginal`, :func:`quad_parts`), (mean, variance) of a row (:func:`row_moments`).
Moments = dict[int, Any]
#: (H, m, Sm, lam, V) of a block (see :func:`quad_parts`).
QuadParts = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def quad_parts(q: Quad, mu: np.ndarray, S: np.ndarray) -> QuadParts:
    """The block's ``H = Ah P``, centred mean ``m = Ah (P mu - c)``, covariance ``Sm = H S H^T``
    and the eigen-decomposition ``(lam, V)`` of its symmetric part."""
    H = q.H
    m = H @ mu - q.Ac
    Sm = H @ S @ H.T
    lam, V = np.linalg.eigh(0.5 * (Sm + Sm.T))
    return H, m, Sm, lam, V


def quad_marginal(q: Quad, mu: np.ndarray, S: np.ndarray, parts: QuadParts | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(lam, delta, t) of the block's marginal generalised chi-square, whitened (``parts``: its
    :func:`quad_parts`, if already computed)."""
    H, m, Sm, lam, V = quad_parts(q, mu, S) if parts is None else parts
    keep = lam > max(RANK_TOL * max(lam[-1], 0.0), ABS_TOL)
    Vk, lk = V[:, keep], lam[keep]
    proj = Vk.T @ m
    q0 = max(float(m @ m - proj @ proj), 0.0)
    return lk, proj / np.sqrt(lk), 1.0 - q0


def _gchi2(lam: np.ndarray, delta: np.ndarray, t: float, rtol: float, atol: float) -> tuple[float, float, float]:
    d = lam.shape[0]
    if d == 0:
        return (1.0, 0.0, 0.0) if t >= 0 else (0.0, 1.0, 0.0)
    if d > 4:
        raise KinrelError(f"domain: a quadratic block of rank {d} > 4 is not supported analytically")
    dirs, wts, offs = sphere_levels(d)
    return gchi2_adapt(lam, delta, float(t), dirs, wts, offs, rtol, atol)


def row_moments(rows: list[Row], mu: np.ndarray, S: np.ndarray) -> tuple[list[float], list[float]]:
    """Means and variances of the rows' ``g . x`` under N(mu, S), all rows at once."""
    Gm = np.array([r.g for r in rows])
    return (Gm @ mu).tolist(), np.einsum("ij,ij->i", Gm @ S, Gm).tolist()


def _row_marginal(r: Row, m: float, v: float) -> tuple[float, float]:
    if v <= 0.0:
        inside = r.lo <= m <= r.hi
        return float(inside), float(not inside)
    sd = np.sqrt(v)
    a, b = (r.lo - m) / sd, (r.hi - m) / sd
    return pdiff(a, b), pout(a, b)


def _pivoted_cholesky(C: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    m = C.shape[0]
    if m == 1:  # the loop below, for one row
        return np.zeros((1, 0)) if C[0, 0] <= tol else np.sqrt(C[:1, :1])
    d = np.diag(C).copy()
    L = np.zeros((m, m))
    piv = list(range(m))
    r = 0
    for k in range(m):
        j = k + int(np.argmax([d[p] for p in piv[k:]]))
        piv[k], piv[j] = piv[j], piv[k]
        pk = piv[k]
        if d[pk] <= tol:
            break
        L[pk, k] = np.sqrt(d[pk])
        for i in piv[k + 1:]:
            L[i, k] = (C[i, pk] - L[i, :k] @ L[pk, :k]) / L[pk, k]
            d[i] -= L[i, k] ** 2
        r = k + 1
    return L[:, :r]


def build_levels(quads: list[Quad], rows: list[Row], mu: np.ndarray, S: np.ndarray,
                 forms: Moments | None = None) -> dict[str, Any]:
    """Whitened sequential levels of the blocks under N(mu, S) (the arrays of the kernels' level layout).

    Each block's variables are conditioned on those of the blocks before it (its own
    covariance minus the explained part, eigen-decomposed); the interval rows follow,
    conditioned on every block variable, by a pivoted Cholesky factor. Raises for blocks
    that share Gaussian directions (no analytic form). ``forms``: the constraints'
    :func:`moments`, if already computed (the first block conditions on nothing: its
    decomposition is its marginal one).
    """
    nrow = len(rows)
    lams, d0s, Gs, qt, ranks, blks = [], [], [], [], [], []
    Cxv = np.zeros((6, 0))
    for b, q in enumerate(quads):
        if b == 0:  # nothing to condition on: K = 0, Sc = Sm, whose eigenvalues are also the marginal ones
            H, m, Sm, lc, V = quad_parts(q, mu, S) if forms is None else forms[id(q)][3]
            lm = lc
        else:
            H = q.H
            m = H @ mu - q.Ac
            K = H @ Cxv
            Sm = H @ S @ H.T
            Sc = Sm - K @ K.T
            lc, V = np.linalg.eigh(0.5 * (Sc + Sc.T))
            lm = np.linalg.eigvalsh(Sm)
        top = max(lm[-1], 0.0)
        rank_m = int(np.count_nonzero(lm > max(RANK_TOL * top, ABS_TOL)))
        keep = lc > max(1e-10 * top, ABS_TOL)  # relative to the marginal scale
        nk = int(keep.sum())
        if nk < rank_m:
            raise KinrelError(
                "domain: quadratic constraints that share Gaussian directions (e.g. two position "
                "balls, or a ball inside a box) have no analytic form here; use Monte Carlo"
            )
        Vk, lk = V[:, keep], lc[keep]
        sl = np.sqrt(lk)
        proj = Vk.T @ m
        lams.append(lk)
        d0s.append(proj / sl)
        qt.append(1.0 - max(float(m @ m - proj @ proj), 0.0))
        ranks.append(nk)
        blks.append(np.full(nk, b, np.int64))
        SH = S @ H.T
        if b:
            Gs.append((Vk.T @ K) / sl[:, None])
            SH -= Cxv @ K.T
        Cxv = np.concatenate([Cxv, (SH @ Vk) / sl], axis=1)
    nq_vars = Cxv.shape[1]
    rL = 0
    if nrow:
        Gm = np.array([r.g for r in rows])
        GS = Gm @ S
        sd = np.sqrt(np.sum(GS * Gm, axis=1))
        my = Gm @ mu
        K = (Gm @ Cxv) / sd[:, None]
        Sc = (GS @ Gm.T) / np.outer(sd, sd) - K @ K.T
        L = _pivoted_cholesky(0.5 * (Sc + Sc.T))
        rL = L.shape[1]
        rlo = (np.array([r.lo for r in rows]) - my) / sd
        rhi = (np.array([r.hi for r in rows]) - my) / sd
    else:
        rlo = rhi = np.zeros(0)
    nv = nq_vars + rL
    qG = np.zeros((nv, nv))
    i = ranks[0] if ranks else 0
    for G in Gs:  # block b's rows: its variables on those of the blocks before it
        qG[i: i + G.shape[0], : G.shape[1]] = G
        i += G.shape[0]
    rC = np.zeros((nrow, nv))
    rlast = np.zeros(nrow, np.int64)
    if nrow:
        rC[:, :nq_vars] = K
        rC[:, nq_vars:nv] = L
        nz = np.abs(rC) > 1e-11
        if not nz.any(axis=1).all():
            raise KinrelError("cov: an interval row has no variance after conditioning (internal)")
        rlast[:] = nv - 1 - np.argmax(nz[:, ::-1], axis=1)
    isq_a = np.zeros(nv, np.int64)
    isq_a[:nq_vars] = 1
    qblk_a = np.zeros(nv, np.int64)
    qlam_a = np.ones(nv)
    qd0_a = np.zeros(nv)
    if nq_vars:
        qblk_a[:nq_vars] = np.concatenate(blks)
        qlam_a[:nq_vars] = np.concatenate(lams)
        qd0_a[:nq_vars] = np.concatenate(d0s)
    qt_a = np.array(qt if qt else [1.0])
    return dict(
        nv=nv, isq=isq_a, qblk=qblk_a, qlam=qlam_a, qd0=qd0_a, qG=qG, qt=qt_a,
        rC=rC, rlo=rlo, rhi=rhi, rlast=rlast, ranks=ranks, rL=rL,
    )


def chord_args(kq: list[Quad], kr: list[Row], S: np.ndarray, forms: Moments) -> tuple[float, ...] | None:
    """The levels of one rank-2 block and one row (a disc and an interval: the cylinder) in
    closed form, the arguments of :func:`~.kernels.chord_levels` before its rule and
    tolerances; None where :func:`build_levels` must decide (a block of another rank, or
    one whose smallest eigenvalue is near its rank thresholds).

    The same levels as :func:`build_levels` gives them, without its general bookkeeping:
    the block's whitened variables ``u = Vk^T H x / sqrt(lam)``, the row's standardised
    ``y = (g . x - m_y) / sd``, its correlations ``c = cov(u, y)`` and the remainder
    ``cz = sqrt(1 - |c|^2)`` (zero at or below the pivoted Cholesky's tolerance).
    """
    q, r = kq[0], kr[0]
    lk, dl, t, (H, _, _, lam, V) = forms[id(q)]
    if lk.shape[0] != 2 or lam.shape[0] != 2 or lam[0] <= max(1e-10 * max(lam[-1], 0.0), ABS_TOL):
        return None
    my, vy = forms[id(r)]
    if vy <= 0.0:
        return None
    sd = float(np.sqrt(vy))
    sl = np.sqrt(lam)
    c = (V.T @ (H @ (S @ r.g))) / (sl * sd)
    cz2 = 1.0 - float(c @ c)
    return (float(lam[0]), float(lam[1]), float(dl[0]), float(dl[1]), float(t), float(c[0]), float(c[1]),
            float(np.sqrt(cz2)) if cz2 > 1e-12 else 0.0, (r.lo - my) / sd, (r.hi - my) / sd)


def moments(quads: list[Quad], rows: list[Row], mu: np.ndarray, S: np.ndarray) -> Moments:
    """id(constraint) -> its marginal form under N(mu, S): :func:`quad_marginal` of a block,
    :func:`row_moments` of a row (computed once per pose, read by the marginals and by h^2)."""
    out: Moments = {}
    for q in quads:
        parts = quad_parts(q, mu, S)
        out[id(q)] = (*quad_marginal(q, mu, S, parts), parts)
    if rows:
        ms, vs = row_moments(rows, mu, S)
        out.update({id(r): (m, v) for r, m, v in zip(rows, ms, vs)})
    return out


def marginals(quads: list[Quad], rows: list[Row], mu: np.ndarray, S: np.ndarray, rtol: float, atol: float,
              forms: Moments | None = None) -> Marginals:
    """id(constraint) -> (inside, outside, err) of each constraint alone (``forms``: their
    :func:`moments`, if already computed)."""
    if forms is None:
        forms = moments(quads, rows, mu, S)
    out = {}
    for q in quads:
        lam, delta, t, _ = forms[id(q)]
        out[id(q)] = _gchi2(lam, delta, t, rtol, atol)
    for r in rows:
        m, v = forms[id(r)]
        out[id(r)] = (*_row_marginal(r, m, v), 0.0)
    return out


#: (inside, outside, err, method) of the kept constraints' joint integral, keyed by their ids.
Joint = dict[tuple[int, ...], tuple[float, float, float, str]]


def engine(quads: list[Quad], rows: list[Row], mu: np.ndarray, S: np.ndarray, rtol: float, atol: float, seed: int,
           cache: Marginals | None = None, joint: Joint | None = None,
           forms: Moments | None = None) -> tuple[float, float, float, str]:
    """(inside, outside, err, method) for the intersection of the blocks under N(mu, S).

    ``cache``: the constraints' :func:`marginals`, ``forms`` their :func:`moments` (both
    computed here if not given); ``joint``: a memo of the joint integrals
    under the same (mu, S, rtol, atol, seed), keyed by the kept constraints, filled and read
    (a domain's position part and the whole domain often keep the same constraints once the
    negligible ones are dropped: their integral is then computed once).
    """
    if not quads and not rows:
        return 1.0, 0.0, 0.0, "empty"
    if forms is None:
        forms = moments(quads, rows, mu, S)
    if cache is None:
        cache = marginals(quads, rows, mu, S, rtol, atol, forms)
    marg = [(*cache[id(q)], "q", i) for i, q in enumerate(quads)]
    marg += [(*cache[id(r)], "r", i) for i, r in enumerate(rows)]
    for pin, pf, e, kind, i in marg:
        if pin == 0.0:
            return 0.0, 1.0, 0.0, "deterministic" if pf == 1.0 and e == 0.0 else "marginal"
    lb = max(m[1] for m in marg)
    total = sum(m[1] for m in marg)
    if total < 1e-20:
        # union bound: F lies in [max_j F_j, sum_j F_j], both below double resolution of R
        return 1.0 - total, lb, total - lb, "union-bound"
    order = sorted(range(len(marg)), key=lambda j: marg[j][1])
    dropped, cum = set(), 0.0
    for j in order:
        if cum + marg[j][1] <= DROP_RTOL * lb:
            cum += marg[j][1]
            dropped.add(j)
        else:
            break
    kept = [marg[j] for j in range(len(marg)) if j not in dropped]
    if not kept:
        return 1.0, 0.0, 0.0, "deterministic"
    if len(kept) == 1:
        pin, pf, e, kind, _ = kept[0]
        return pin, pf, e + cum, "gen-chi2" if kind == "q" else "normal"
    kq = [quads[m[4]] for m in kept if m[3] == "q"]
    kr = [rows[m[4]] for m in kept if m[3] == "r"]
    key = tuple(id(c) for c in kq + kr)
    if joint is not None and key in joint:
        pin, pf, e, method = joint[key]
        return pin, pf, e + cum, method
    pin, pf, e, method = _joint(kq, kr, mu, S, rtol, atol, seed, forms)
    if joint is not None:
        joint[key] = pin, pf, e, method
    return pin, pf, e + cum, method


def _joint(kq: list[Quad], kr: list[Row], mu: np.ndarray, S: np.ndarray, rtol: float, atol: float,
           seed: int, forms: Moments) -> tuple[float, float, float, str]:
    """(inside, outside, err, method) of the intersection of at least two kept constraints."""
    chord = chord_args(kq, kr, S, forms) if len(kq) == 1 and len(kr) == 1 else None
    if chord is None:
        L = build_levels(kq, kr, mu, S, forms)
        nv = L["nv"]
        if len(kq) == 1 and L["ranks"][0] == 2 and len(kr) == 1 and L["rL"] <= 1:
            c = L["rC"][0]
            chord = (L["qlam"][0], L["qlam"][1], L["qd0"][0], L["qd0"][1], L["qt"][0], c[0], c[1],
                     c[2] if nv == 3 else 0.0, L["rlo"][0], L["rhi"][0])
    if chord is not None:
        xg, wg, go = gl_levels(CHORD_SIZES)
        pin, pf, e = chord_levels(*chord, xg, wg, go, rtol, atol)  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
        return pin, pf, e, "chord-quadrature"
    args = (L["isq"], L["qblk"], L["qlam"], L["qd0"], L["qG"], L["qt"], L["rC"], L["rlo"], L["rhi"], L["rlast"])
    if nv <= 3 and (not kq or (len(kq) == 1 and L["ranks"][0] == 1)):
        sizes = SEQ_SIZES[nv]
        res = [seq_gl(nv, *args, *gauss_legendre(n)) for n in sizes[:2]]
        e = max(abs(res[1][0] - res[0][0]), abs(res[1][1] - res[0][1]))
        k = 2
        while e > max(atol, rtol * min(res[-1])) and k < len(sizes):
            res.append(seq_gl(nv, *args, *gauss_legendre(sizes[k])))
            e = max(abs(res[-1][0] - res[-2][0]), abs(res[-1][1] - res[-2][1]))
            k += 1
        return res[-1][0], res[-1][1], e, "gauss-legendre"
    rng = np.random.default_rng(seed)
    primes = np.array([2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37], float)[: max(nv, 1)]
    gens = np.sqrt(primes) % 1.0
    npts = 1 << 12
    while True:
        shifts = rng.random((10, max(nv, 1)))
        p, se = seq_qmc(nv, *args, npts, shifts, gens)
        if 3 * se <= max(atol, rtol * min(p, 1 - p), 1e-6) or npts >= (1 << 15):
            break
        npts <<= 1
    p = min(max(p, 0.0), 1.0)
    return p, 1.0 - p, 3 * se, "genz-qmc"
