"""Rare failures: importance sampling that surrounds the nominal pose, subset simulation.

The pose must lie *inside* Omega, so the failure set surrounds the nominal point on every
side; a proposal centred on one most-probable failure point misses most of it. The
default ``is`` proposal is therefore **directional sampling** in the whitened parameter
space ``z`` (independent standard normals, ``e = T(z)`` through the Cholesky factor and
the copula): for a uniformly random direction ``a`` the failure probability along the
ray is exact in closed form, ``P(fail | a) = sum over the failure intervals [r1, r2] of
P(r1 < chi_k < r2)``; the intervals are found by scanning the margin on a radial grid
(every sign change is bracketed, so non-monotone rays are handled) and refining each
root (Illinois). ``E[P(fail | a)] = p_f`` exactly. The alternative ``proposal="inflated"``
is a Gaussian with the covariance scaled by ``inflation**2`` centred at the mean
(defensive: it also covers every side).

Subset simulation (Au & Beck 2001): conditional levels with p0 = 0.1, modified
Metropolis (component-wise) chains, CoV from the chain correlations; independent runs are
added until the relative target is met.
"""
from __future__ import annotations

import math
from typing import Literal

import numba as nb
import numpy as np

from kinrel._core.validation import KinrelError, check_choice
from kinrel._numba.rng import ZIG_R, ZIG_X, normals_block, seed_key, std_normal, stream_state
from kinrel.domains.encoding import margin_encoded
from kinrel.reliability.montecarlo.compile import Compiled
from kinrel.reliability.montecarlo.kernels import _deviation, _params_from_z, _pose
from kinrel.reliability.montecarlo.results import compiled, sampled_result
from kinrel.reliability.montecarlo.sampling import margins
from kinrel.reliability.montecarlo.stopping import Sequential
from kinrel.reliability.options import DEFAULT_MAX, Options, Progress, estimator
from kinrel.reliability.problem import Problem, ReliabilityResult

__all__ = ["directional_is", "subset", "chi_sf"]

_DIR_BLOCK = 256


@nb.njit(cache=True)
def chi_sf(d, r):
    """P(chi_d > r) (d integer >= 1) by the exact finite sums (relative accuracy in the tail)."""
    if r <= 0.0:
        return 1.0
    y = 0.5 * r * r
    if d % 2 == 0:
        term = math.exp(-y)
        s = term
        for j in range(1, d // 2):
            term *= y / j
            s += term
        return min(s, 1.0)
    s = math.erfc(math.sqrt(y))
    term = math.exp(-y) * math.sqrt(y) / math.gamma(1.5)
    for j in range((d - 1) // 2):
        if j > 0:
            term *= y / (j + 0.5)
        s += term
    return min(s, 1.0)


@nb.njit(cache=True, inline="always")
def _g_ray(r, u, z, e, R, p, x, kinds, vals, c0, s0, pmap, cidx, consts,
           means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams):
    for j in range(u.shape[0]):
        z[j] = r * u[j]
    _params_from_z(z, e, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
    _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, p)
    _deviation(R, p, x)
    return margin_encoded(dcodes, dparams, x)


@nb.njit(cache=True, parallel=True)
def _directional(key, start, ndir, rmax, nstep, zx, zr, kinds, vals, c0, s0, pmap, cidx, consts,
                 means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams, J,
                 qM, qo, qptr, rG, rlo, rhi, out_p, out_eval, out_roots):
    """Conditional failure probability along ``ndir`` random directions (exact radial law)."""
    k = means.shape[0]
    nblk = (ndir + 255) // 256
    h = rmax / nstep
    for b in nb.prange(nblk):
        u = np.empty(k)
        z = np.empty(k)
        e = np.empty(k)
        R = np.empty((3, 3))
        p = np.empty(3)
        x = np.empty(6)
        for d in range(b * 256, min(ndir, b * 256 + 256)):
            st = stream_state(key, start + d)
            nrm = 0.0
            for j in range(k):
                st, zz = std_normal(st, zx, zr)
                u[j] = zz
                nrm += zz * zz
            nrm = math.sqrt(nrm)
            for j in range(k):
                u[j] /= nrm
            nev = 1
            g_prev = _g_ray(0.0, u, z, e, R, p, x, kinds, vals, c0, s0, pmap, cidx, consts,
                            means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams)
            r_prev = 0.0
            failing = g_prev < 0.0
            r_enter = 0.0
            pf = 0.0
            nroots = 0
            for i in range(1, nstep + 1):
                r_i = i * h
                g_i = _g_ray(r_i, u, z, e, R, p, x, kinds, vals, c0, s0, pmap, cidx, consts,
                             means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams)
                nev += 1
                if (g_i < 0.0) != failing:
                    # Illinois regula falsi on [r_prev, r_i]
                    a, fa, bb, fb = r_prev, g_prev, r_i, g_i
                    side = 0
                    c = 0.5 * (a + bb)
                    for it in range(60):
                        c = (a * fb - bb * fa) / (fb - fa) if fb != fa else 0.5 * (a + bb)
                        if not (min(a, bb) < c < max(a, bb)):
                            c = 0.5 * (a + bb)
                        fc = _g_ray(c, u, z, e, R, p, x, kinds, vals, c0, s0, pmap, cidx, consts,
                                    means, codes, lpar, ldiag, orow, ocol, oval, nonnormal, dcodes, dparams)
                        nev += 1
                        if (fc < 0.0) == (fb < 0.0):
                            bb, fb = c, fc
                            if side == -1:
                                fa *= 0.5
                            side = -1
                        else:
                            a, fa = c, fc
                            if side == 1:
                                fb *= 0.5
                            side = 1
                        if abs(bb - a) <= 1e-10 * (1.0 + c):
                            break
                    root = 0.5 * (a + bb)
                    nroots += 1
                    if failing:
                        pf += chi_sf(k, r_enter) - chi_sf(k, root)
                    else:
                        r_enter = root
                    failing = not failing
                r_prev = r_i
                g_prev = g_i
            if failing:
                pf += chi_sf(k, r_enter)
            out_p[d] = pf
            out_eval[d] = nev
            out_roots[d] = nroots


@estimator("is")
def directional_is(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None,
                   rel_ci: float | None = None, stability: float | bool | None = None, max_samples: int = DEFAULT_MAX,
                   time_budget: float | None = None, seed: int | None = 0, confidence: float = 0.95,
                   progress: Progress | None = None, baselines: bool = False,
                   proposal: Literal["directional", "inflated"] = "directional", inflation: float = 2.0,
                   grid: int = 64) -> ReliabilityResult:
    """Importance sampling for rare failures surrounding the nominal pose.

    Reports the effective sample size. The default target is ``rel_ci = 0.1``.

    Parameters
    ----------
    problem : Problem
    {sampling_options}
        Here ``samples`` counts directions (or proposal draws).
    proposal : {"directional", "inflated"}
        ``"directional"``: the exact radial law along each random direction;
        ``"inflated"``: a Gaussian with the covariance times ``inflation**2``.
    inflation : float
        Standard-deviation factor of the inflated proposal (>= 1; 2).
    grid : int
        Radial grid points up to ``r_max`` (where P(chi_k > r_max) = 1e-18) for the
        directional proposal (>= 4; 64).

    Returns
    -------
    ReliabilityResult
    """
    o = Options.of(locals(), default_target=("rel_ci", 0.1))
    prop = check_choice(proposal, "proposal", ("directional", "inflated"))
    seq = Sequential("is", o)
    cp = compiled(problem)
    key, entropy = seed_key(o.seed)
    k = cp.k
    z = o.z
    if prop == "directional":
        from scipy import stats  # lazy: scipy.stats costs ~0.7 s to import

        rmax = float(stats.chi.isf(1e-18, k))
        nstep = int(grid)
        if nstep < 4:
            raise KinrelError(f"grid: expected an integer >= 4, got {grid!r}")
        ps, evals, multi = [], 0, 0
        n = 0
        step = o.samples if o.samples else 2048
        while True:
            add = step
            out_p = np.zeros(add)
            out_e = np.zeros(add, dtype=np.int64)
            out_r = np.zeros(add, dtype=np.int64)
            K_args = cp.args()
            _directional(np.uint64(key), np.int64(n), np.int64(add), rmax, np.int64(nstep), ZIG_X, ZIG_R, *K_args,
                         out_p, out_e, out_r)  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
            ps.append(out_p)
            multi += int(np.count_nonzero(out_r > 1))
            evals += int(out_e.sum())
            n += add
            allp = np.concatenate(ps)
            pf = float(allp.mean())
            se = float(allp.std(ddof=1) / math.sqrt(n)) if n > 1 else pf
            se = max(se, 1e-7 * pf)  # radial roots are refined to 1e-10 (relative): numerical floor
            lo_f, hi_f = pf - z * se, pf + z * se
            seq.record(evals, 1 - pf, 1 - hi_f, 1 - lo_f)
            if o.samples:
                break
            if seq.met(1 - pf, 1 - hi_f, 1 - lo_f) or seq.out_of_budget(evals):
                break
            tgt = seq.target_half_width(1 - pf)
            need = n * ((z * se) / tgt) ** 2 * 1.1 if (tgt and se > 0) else 2 * n
            step = int(min(max(need - n, 1024), 4 * n))
            if o.time_budget is not None:
                rate = n / max(seq.elapsed, 1e-9)
                step = int(max(256, min(step, (o.time_budget - seq.elapsed) * rate)))
        seq.finish(evals, 1 - pf, 1 - hi_f, 1 - lo_f)
        ess = float(allp.sum() ** 2 / (allp**2).sum()) if allp.sum() > 0 else 0.0
        details = {
            "proposal": "directional",
            "directions": n,
            "model_evaluations": evals,
            "effective_sample_size": ess,
            "plain_mc_equivalent": float(pf * (1 - pf) / se**2) if se > 0 else math.inf,
            "cov": float(se / pf) if pf > 0 else math.inf,
            "r_max": rmax,
            "grid": nstep,
            "rays_with_several_roots": multi,
            "seed_entropy": entropy,
        }
        if ess < 30:
            seq.warn(f"is: effective sample size {ess:.1f} is small; the interval may be unreliable")
        return sampled_result(problem, "is", seq, 1.0 - pf, 1.0 - hi_f, 1.0 - lo_f, evals, entropy=entropy, fp=pf,
                              details=details,
                              notes=("directional importance sampling in the whitened parameter space (exact radial law)",))
    # ------------------------------------------------------------ inflated Gaussian
    s = float(inflation)
    if not (s >= 1.0):
        raise KinrelError(f"inflation: expected a number >= 1, got {inflation!r}")
    sw = sw2 = 0.0
    n = 0
    nfail = 0
    chunk = o.samples if o.samples else 1 << 16
    while True:
        m = min(chunk, 1 << 18) if not o.samples else min(o.samples - n, 1 << 18)
        Z = np.empty((m, k))
        normals_block(np.uint64(key), np.int64(n), Z, ZIG_X, ZIG_R)
        Z *= s
        g = margins(cp, Z)
        r2 = np.einsum("ij,ij->i", Z, Z)
        logw = k * math.log(s) - 0.5 * r2 * (1.0 - 1.0 / (s * s))
        w = np.where(g < 0.0, np.exp(logw), 0.0)
        sw += float(w.sum())
        sw2 += float((w * w).sum())
        nfail += int(np.count_nonzero(g < 0.0))
        n += m
        pf = sw / n
        var = max(sw2 / n - pf * pf, 0.0) / n
        se = math.sqrt(var)
        lo_f, hi_f = pf - z * se, pf + z * se
        seq.record(n, 1 - pf, 1 - hi_f, 1 - lo_f)
        if o.samples:
            if n >= o.samples:
                break
            continue
        if (nfail > 0 and seq.met(1 - pf, 1 - hi_f, 1 - lo_f)) or seq.out_of_budget(n):
            break
        chunk = n
    seq.finish(n, 1 - pf, 1 - hi_f, 1 - lo_f)
    ess = sw * sw / sw2 if sw2 > 0 else 0.0
    if ess < 30:
        seq.warn(f"is: effective sample size {ess:.1f} is small; the interval may be unreliable")
    details = {"proposal": "inflated", "inflation": s, "effective_sample_size": ess, "failures": nfail,
               "cov": float(se / pf) if pf > 0 else math.inf, "seed_entropy": entropy}
    return sampled_result(problem, "is", seq, 1.0 - pf, 1.0 - hi_f, 1.0 - lo_f, n, entropy=entropy, fp=pf, details=details,
                          notes=("importance sampling with a variance-inflated Gaussian centred at the mean",))


# ----------------------------------------------------------------------------- subset
def _subset_run(cp: Compiled, rng: np.random.Generator, key: np.uint64, start: int, N: int, p0: float,
                max_levels: int, spread: float) -> tuple[float, float, int, int, list[float]]:
    """One subset-simulation run: (pf, cov^2, levels, evaluations, thresholds)."""
    k = cp.k
    Z = np.empty((N, k))
    normals_block(np.uint64(key), np.int64(start), Z, ZIG_X, ZIG_R)
    Y = -margins(cp, Z)  # failure: Y > 0
    nev = N
    Nc = int(round(p0 * N))
    Ns = N // Nc
    pf = 1.0
    d2 = 0.0
    thresholds: list[float] = []
    Ychains = np.empty((0, 0))  # the previous level's chains (read from level 1 on)
    for level in range(max_levels):
        order = np.argsort(-Y, kind="stable")
        b = Y[order[Nc - 1]]
        if b >= 0.0 or level == max_levels - 1:
            frac = np.count_nonzero(Y > 0.0) / N
            pf *= frac
            if frac > 0:
                gam = 0.0 if level == 0 else _gamma(ind_chains(Ychains, 0.0), frac)
                d2 += (1 - frac) / (frac * N) * (1 + gam)
            else:
                d2 = math.inf
            thresholds.append(0.0)
            return pf, d2, level + 1, nev, thresholds
        pl = Nc / N
        gam = 0.0 if level == 0 else _gamma(ind_chains(Ychains, b), pl)
        d2 += (1 - pl) / (pl * N) * (1 + gam)
        pf *= pl
        thresholds.append(float(b))
        seeds = order[:Nc]
        cur = Z[seeds].copy()
        ycur = Y[seeds].copy()
        Zc = np.empty((Nc, Ns, k))
        Yc = np.empty((Nc, Ns))
        Zc[:, 0], Yc[:, 0] = cur, ycur
        for step in range(1, Ns):
            xi = cur + spread * rng.standard_normal(cur.shape)
            ratio = np.exp(-0.5 * (xi * xi - cur * cur))
            acc = rng.random(cur.shape) < ratio
            cand = np.where(acc, xi, cur)
            moved = acc.any(axis=1)
            yc = ycur.copy()
            if moved.any():
                yc[moved] = -margins(cp, cand[moved])
                nev += int(moved.sum())
            ok = moved & (yc > b)
            cur = np.where(ok[:, None], cand, cur)
            ycur = np.where(ok, yc, ycur)
            Zc[:, step], Yc[:, step] = cur, ycur
        Ychains = Yc
        Z = Zc.reshape(-1, k)
        Y = Yc.reshape(-1)
    return pf, d2, max_levels, nev, thresholds  # pragma: no cover


def ind_chains(Yc: np.ndarray, b: float) -> np.ndarray:
    return (Yc > b).astype(float)


def _gamma(I: np.ndarray, p: float) -> float:
    """Au & Beck's correlation factor of the level indicator along the chains (Nc, Ns)."""
    Nc, Ns = I.shape
    N = Nc * Ns
    R0 = p * (1 - p)
    if R0 <= 0:
        return 0.0
    gam = 0.0
    for kk in range(1, Ns):
        Rk = (I[:, : Ns - kk] * I[:, kk:]).sum() / (N - kk * Nc) - p * p
        gam += 2 * (1 - kk / Ns) * Rk / R0
    return max(gam, 0.0)


@estimator("subset")
def subset(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None,
           rel_ci: float | None = None, stability: float | bool | None = None, max_samples: int = DEFAULT_MAX,
           time_budget: float | None = None, seed: int | None = 0, confidence: float = 0.95,
           progress: Progress | None = None, baselines: bool = False, level_samples: int = 4000, p0: float = 0.1,
           max_levels: int = 20, spread: float = 1.0) -> ReliabilityResult:
    """Subset simulation (modified Metropolis, conditional probability p0 = 0.1).

    Independent runs are averaged until the target (default ``rel_ci = 0.1``) is met; the
    CoV per run is Au & Beck's, the interval ``pf exp(+-z cov)``. Subset simulation has an
    O(1/N) bias.

    Parameters
    ----------
    problem : Problem
    {sampling_options}
        Here ``samples`` / ``level_samples`` is the number of independent runs.
    level_samples : int
        Samples per level (>= 100; 4000), rounded to a multiple of 1 / p0.
    p0 : float
        Conditional probability of a level, 1/m with m an integer >= 3 (0.1).
    max_levels : int
        Most levels per run (20).
    spread : float
        Proposal standard deviation of the chains in the whitened space (1.0).

    Returns
    -------
    ReliabilityResult
    """
    o = Options.of(locals(), default_target=("rel_ci", 0.1))
    N = int(level_samples)
    p0 = float(p0)
    if N < 100:
        raise KinrelError(f"level_samples: expected an integer >= 100, got {level_samples!r}")
    if not (0.0 < p0 < 0.5) or abs(1 / p0 - round(1 / p0)) > 1e-9:
        raise KinrelError(f"p0: expected 1/m with m an integer >= 3 (e.g. 0.1), got {p0}")
    N = int(round(N * p0) / p0)
    seq = Sequential("subset", o)
    cp = compiled(problem)
    key, entropy = seed_key(o.seed)
    ss = np.random.SeedSequence(entropy)
    z = o.z
    runs = []
    nev = 0
    nruns_target = 1 if o.samples is None else max(1, o.samples // N)
    i = 0
    while True:
        rng = np.random.default_rng(ss.spawn(1)[0])
        pf_i, d2_i, lev, ne, thr = _subset_run(cp, rng, key, i * N, N, p0, int(max_levels), float(spread))
        runs.append((pf_i, d2_i, lev, thr))
        nev += ne
        i += 1
        pfs = np.array([r[0] for r in runs])
        d2s = np.array([r[1] for r in runs])
        pf = float(pfs.mean())
        # variance of the mean of independent runs: from each run's Au-Beck CoV
        var = float(np.sum((pfs**2) * d2s)) / len(runs) ** 2 if np.all(np.isfinite(d2s)) else math.inf
        if len(runs) >= 4:
            var = max(var, float(pfs.var(ddof=1)) / len(runs))
        cov = math.sqrt(var) / pf if pf > 0 else math.inf
        lo_f = pf * math.exp(-z * cov) if math.isfinite(cov) else 0.0
        hi_f = pf * math.exp(z * cov) if math.isfinite(cov) else 1.0
        seq.record(nev, 1 - pf, 1 - hi_f, 1 - lo_f)
        if o.samples is not None:
            if i >= nruns_target:
                break
            continue
        if seq.met(1 - pf, 1 - hi_f, 1 - lo_f) or seq.out_of_budget(nev):
            break
    seq.finish(nev, 1 - pf, 1 - hi_f, 1 - lo_f)
    details = {
        "runs": len(runs),
        "level_samples": N,
        "p0": p0,
        "levels": [r[2] for r in runs],
        "thresholds": runs[0][3],
        "cov": cov,
        "model_evaluations": nev,
        "seed_entropy": entropy,
    }
    return sampled_result(problem, "subset", seq, 1.0 - pf, 1.0 - hi_f, 1.0 - lo_f, nev, entropy=entropy, fp=pf,
                          details=details,
                          notes=("subset simulation (Au & Beck), modified Metropolis; interval pf*exp(+-z CoV), O(1/N) bias",))
