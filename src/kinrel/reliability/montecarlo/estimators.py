"""Sampling estimators of the exact-kinematics reliability: mc, qmc, lhs, cv.

All take the shared sampling options (:mod:`kinrel.reliability.options`, which also states
the seed convention) and return a :class:`~kinrel.reliability.ReliabilityResult` with
``model="exact kinematics"``, ``exact=True``, the interval, N, the elapsed time of the
estimate and its convergence history; ``position_reliability`` /
``orientation_reliability`` from the same samples (the domain's position and orientation
primitives counted apart, intervals in ``details["position_ci"]`` /
``details["orientation_ci"]``; None for a coupled domain; for ``cv`` each part uses the
same first-order control, with its own optimal ``b``); ``details`` carries the first-order
value beside it (``first_order``, ``first_order_bias``) and, with ``baselines=True``, the
paper's baselines (worst-case stack-up, joint-clearance model) and their cost.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.validation import KinrelError, check_choice
from kinrel._numba.rng import seed_key
from kinrel.reliability.montecarlo.compile import Compiled
from kinrel.reliability.montecarlo.kernels import BLOCK
from kinrel.reliability.montecarlo.results import compiled, first_order_value, sampled_result
from kinrel.reliability.montecarlo.sampling import count_inside, inside_points, parts
from kinrel.reliability.montecarlo.stopping import Sequential, clopper_pearson, t_interval, wilson, wilson_bounds
from kinrel.reliability.options import DEFAULT_MAX, Options, Progress, estimator
from kinrel.reliability.problem import Problem, ReliabilityResult

__all__ = ["mc", "qmc", "lhs", "cv", "cv_stats", "cv_statistics", "mc_run", "cv_run", "CV_FIRST"]

_MIN_BATCH = 16 * BLOCK
_POINT_CHUNK = 1 << 15  # QMC/LHS points evaluated per kernel call (bounded memory)
_INTERVALS: dict[str, Callable[[int, int, float], tuple[float, float]]] = {
    "wilson": wilson, "clopper-pearson": clopper_pearson}


# ----------------------------------------------------------------------------- helpers
def _first_half(blocks: list[np.ndarray], n: int) -> tuple[np.ndarray | None, int]:
    """Counts summed over the whole blocks of the first half of n samples, and their number."""
    half = (n // 2) // BLOCK
    if not half:
        return None, 0
    return np.concatenate(blocks)[:half].sum(axis=0), half * BLOCK


def _parts(cp: Compiled, n_pos: int, n_ori: int, n: int,
           ci_fn: Callable[[int, int, float], tuple[float, float]] | None = None, confidence: float = 0.95):
    """(position, orientation, details) reliabilities of the domain's parts from counts in
    the same samples; (None, None, {}) when a coupled primitive ties them."""
    ok_p, ok_o = parts(cp)
    if not (ok_p and ok_o) or n <= 0:
        return None, None, {}
    det = {}
    if ci_fn is not None:
        det = {"position_ci": tuple(map(float, ci_fn(int(n_pos), int(n), confidence))),
               "orientation_ci": tuple(map(float, ci_fn(int(n_ori), int(n), confidence)))}
    return n_pos / n, n_ori / n, det


# ----------------------------------------------------------------------------- mc
@estimator("mc")
def mc(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None, rel_ci: float | None = None,
       stability: float | bool | None = None, max_samples: int = DEFAULT_MAX, time_budget: float | None = None,
       seed: int | None = 0, confidence: float = 0.95, progress: Progress | None = None, baselines: bool = False,
       interval: Literal["wilson", "clopper-pearson"] = "wilson") -> ReliabilityResult:
    """Plain Monte Carlo of the exact kinematics (fused Numba kernel).

    The same seed gives the same result whatever the thread count; the first N samples are
    those of :func:`~kinrel.reliability.montecarlo.sample_deviations` with that seed.

    Parameters
    ----------
    problem : Problem
    {sampling_options}
    interval : {"wilson", "clopper-pearson"}
        The binomial interval (Wilson score, or the exact conservative one).

    Returns
    -------
    ReliabilityResult
    """
    o = Options.of(locals())
    check_choice(interval, "interval", _INTERVALS)
    seq = Sequential("mc", o)
    cp = compiled(problem)
    key, entropy = seed_key(o.seed)
    return mc_run(problem, o, seq, cp, key, entropy, interval=interval)


def mc_run(problem: Problem, o: Options, seq: Sequential, cp: Compiled, key: np.uint64, entropy: int | None, *,
           interval: str = "wilson", pilot: np.ndarray | None = None) -> ReliabilityResult:
    """The loop of :func:`mc` (validated options, its clock, the compiled problem and the stream).

    ``pilot`` : (blocks, 8) int, optional
        :func:`~kinrel.reliability.montecarlo.sampling.count_inside` counts of the samples
        ``0 .. m - 1`` of the same stream (``m`` a multiple of the block size, or all the
        samples asked for): they are the first batch, not drawn again (``auto``'s pilot).
    """
    ci_fn = check_choice(interval, "interval", _INTERVALS)
    blocks: list[np.ndarray] = []  # per-block counts (integers: exact, order-independent)
    n = 0
    inside = 0
    n_pos = n_ori = 0
    target_n = o.samples
    step = min(_MIN_BATCH, target_n) if target_n else _MIN_BATCH
    while True:
        if pilot is not None:
            c, pilot = pilot, None
            add = int(c[:, 3].sum())
        else:
            add = (target_n - n) if target_n else step
            if target_n:
                add = min(add, 1 << 24)
            c = count_inside(cp, key, n, add)
        blocks.append(c[:, 0])
        inside += int(c[:, 0].sum())
        n_pos += int(c[:, 4].sum())
        n_ori += int(c[:, 5].sum())
        n += add
        r = inside / n
        lo, hi = ci_fn(inside, n, o.confidence)
        seq.record(n, r, lo, hi)
        if target_n:
            if n >= target_n:
                break
            continue
        h, nh = _first_half(blocks, n)
        r_half = None if h is None else float(h) / nh
        if seq.met(r, lo, hi, r_half) or seq.out_of_budget(n):
            break
        step = seq.next_size(n, r, lo, hi, minimum=_MIN_BATCH)
        step = int(math.ceil(step / BLOCK) * BLOCK)
        if step <= 0:
            break
    h, nh = _first_half(blocks, n)
    r_half = None if h is None else float(h) / nh
    seq.finish(n, r, lo, hi, r_half)
    details = {"interval": interval, "stability": None if r_half is None else abs(r - r_half) / max(r, 1e-300)}
    rp, ro, dparts = _parts(cp, n_pos, n_ori, n, ci_fn, o.confidence)
    details.update(dparts)
    return sampled_result(problem, "mc", seq, r, lo, hi, n, entropy=entropy, fp=(n - inside) / n, details=details,
                          notes=(f"plain Monte Carlo, {interval} interval",), position=rp, orientation=ro)


# ----------------------------------------------------------------------------- qmc / lhs
def _replicate_interval(fractions: list[float], k: int, n: int, confidence: float) -> tuple[float, float, float]:
    """(mean, low, high) over replicates (Student t); Wilson on the pooled k of n when all replicates agree."""
    r, lo, hi = t_interval(np.array(fractions), confidence)
    if lo == hi:  # every replicate identical (e.g. no failure seen)
        lo, hi = wilson(k, n, confidence)
    return r, lo, hi


def _replicated(problem: Problem, method: str, o: Options, make_gen, ss: np.random.SeedSequence, replicates: int, *,
                first_n: int, grow: str):
    """Randomised point sets (replicates), CI by Student t across them.

    ``grow="double"``: each round doubles every replicate's points (Sobol' balance);
    ``grow="replicates"``: each round adds replicates of fixed size.
    """
    seq = Sequential(method, o)
    cp = compiled(problem)
    R = replicates
    gens = [make_gen(child) for child in ss.spawn(R)]
    counts = [0] * R
    pos = [0] * R
    ori = [0] * R
    sizes = [0] * R
    per_rep_first = first_n
    if o.samples is not None:
        per_rep_first = max(1, o.samples // R)

    def run(rep_idx, npts):
        g = gens[rep_idx]
        done = 0
        while done < npts:
            m = min(_POINT_CHUNK, npts - done)
            U = g(m)
            U = np.clip(U, 1e-300, 1.0 - 2.0**-53)
            c = inside_points(cp, U, uniform=True)
            counts[rep_idx] += int(c[0])
            pos[rep_idx] += int(c[1])
            ori[rep_idx] += int(c[2])
            sizes[rep_idx] += m
            done += m

    def add_replicates(count):
        """``count`` fresh randomisations with as many points as the others."""
        base = len(gens)
        for child in ss.spawn(count):
            gens.append(make_gen(child))
            counts.append(0)
            pos.append(0)
            ori.append(0)
            sizes.append(0)
        for i in range(base, len(gens)):
            run(i, sizes[0])

    def estimate():
        vals = [c / s for c, s in zip(counts, sizes)]
        tot_n = sum(sizes)
        r, lo, hi = _replicate_interval(vals, sum(counts), tot_n, o.confidence)
        return r, lo, hi, tot_n, vals

    for i in range(R):
        run(i, per_rep_first)
    r, lo, hi, n, vals = estimate()
    seq.record(n, r, lo, hi)
    prev_r = None
    confirmed = False
    while o.samples is None:
        if seq.out_of_budget(n):
            break
        if seq.met(r, lo, hi, prev_r):
            if confirmed or n + sizes[0] * R > o.max_samples:
                break
            # the first time the target is met, R fresh randomisations of the same size join the estimate
            # before it may stop: the stop no longer rests only on replicates whose spread decided it
            # (measured, insertion study, ci_half_width 2e-3, 400 seeds: coverage 92.0 % before, 94.0 % with it)
            confirmed = True
            prev_r = r
            add_replicates(R)
            r, lo, hi, n, vals = estimate()
            seq.record(n, r, lo, hi)
            continue
        prev_r = r
        if grow == "double":
            add = sizes[0]
            if n + add * len(gens) > o.max_samples:
                break
            for i in range(len(gens)):
                run(i, add)
        else:
            shrink = (0.5 * (hi - lo)) / max(seq.target_half_width(r) or 1e-300, 1e-300)  # current / target half-width
            more = max(2, min(len(gens), int(math.ceil(len(gens) * shrink ** 2 * 1.1 - len(gens)))))
            more = min(more, max(1, (o.max_samples - n) // max(sizes[0], 1)))
            if more <= 0:
                break
            add_replicates(more)
        r, lo, hi, n, vals = estimate()
        seq.record(n, r, lo, hi)
    seq.finish(n, r, lo, hi, prev_r)
    rp, ro, dparts = _parts(cp, sum(pos), sum(ori), n)
    if rp is not None:
        for name, cnt in (("position_ci", pos), ("orientation_ci", ori)):
            _, plo, phi = _replicate_interval([c / s for c, s in zip(cnt, sizes)], sum(cnt), n, o.confidence)
            dparts[name] = (float(max(plo, 0.0)), float(min(phi, 1.0)))
    details = {"replicates": len(vals), "replicate_std": float(np.std(vals, ddof=1)), **dparts}
    return seq, r, lo, hi, n, details, rp, ro


def _replicates(replicates: int) -> int:
    if isinstance(replicates, bool) or int(replicates) != replicates or replicates < 2:
        raise KinrelError(f"replicates: expected an integer >= 2, got {replicates!r}")
    return int(replicates)


@estimator("qmc")
def qmc(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None, rel_ci: float | None = None,
        stability: float | bool | None = None, max_samples: int = DEFAULT_MAX, time_budget: float | None = None,
        seed: int | None = 0, confidence: float = 0.95, progress: Progress | None = None, baselines: bool = False,
        replicates: int = 16, points: int = 1024) -> ReliabilityResult:
    """Randomised quasi-Monte Carlo: scrambled Sobol' (Owen), replicates, Student-t interval.

    Normals by the inverse CDF (in the kernel); other laws through the copula as in ``mc``.

    Parameters
    ----------
    problem : Problem
    {sampling_options}
    replicates : int
        Independent scramblings (>= 2; 16). With a stopping target, the first time it is met
        as many fresh scramblings join before the run may stop (so the interval does not rest
        only on the replicates whose spread decided the stop).
    points : int
        Initial points per replicate, a power of 2 (1024); each round doubles them. With
        ``samples``, the points per replicate are ``samples / replicates`` rounded down to
        a power of 2.

    Returns
    -------
    ReliabilityResult
    """
    o = Options.of(locals())
    k = problem.errors.size
    if k > 21201:
        raise KinrelError(f"qmc: Sobol' supports up to 21201 dimensions, the error model has {k}")
    R = _replicates(replicates)
    pts = int(points)
    if pts < 2 or pts & (pts - 1):
        raise KinrelError(f"points: expected a power of 2 >= 2, got {points}")

    from scipy.stats import qmc as sqmc  # lazy: scipy.stats costs ~0.7 s to import

    def make_gen(child):
        s = sqmc.Sobol(d=k, scramble=True, seed=np.random.default_rng(child))
        return lambda m: s.random(m)

    if o.samples is not None:
        per = max(2, o.samples // R)
        if per & (per - 1):
            per = 1 << int(math.floor(math.log2(per)))  # keep Sobol' balance
        o = dataclasses.replace(o, samples=per * R)
        pts = per
    _, entropy = seed_key(o.seed)
    seq, r, lo, hi, n, details, rp, ro = _replicated(problem, "qmc", o, make_gen, np.random.SeedSequence(entropy), R,
                                                     first_n=pts, grow="double")
    details["points_per_replicate"] = n // details["replicates"]
    return sampled_result(problem, "qmc", seq, r, lo, hi, n, entropy=entropy, details=details, position=rp,
                          orientation=ro,
                          notes=("randomised scrambled Sobol' (QMC); interval from independent scramblings (Student t)",))


@estimator("lhs")
def lhs(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None, rel_ci: float | None = None,
        stability: float | bool | None = None, max_samples: int = DEFAULT_MAX, time_budget: float | None = None,
        seed: int | None = 0, confidence: float = 0.95, progress: Progress | None = None, baselines: bool = False,
        replicates: int = 16, points: int = 8192) -> ReliabilityResult:
    """Latin hypercube sampling, replicated; Student-t interval across replicates.

    Parameters
    ----------
    problem : Problem
    {sampling_options}
    replicates : int
        Initial replicates (>= 2; 16); each round adds replicates (bounded memory); the first
        time a stopping target is met, as many fresh ones join before the run may stop.
    points : int
        Points per replicate (>= 2; 8192); with ``samples``, ``samples / replicates``.

    Returns
    -------
    ReliabilityResult
    """
    o = Options.of(locals())
    k = problem.errors.size
    R = _replicates(replicates)
    pts = int(points)
    if pts < 2:
        raise KinrelError(f"points: expected an integer >= 2, got {points}")
    if o.samples is not None:
        pts = max(2, o.samples // R)
        o = dataclasses.replace(o, samples=pts * R)

    from scipy.stats import qmc as sqmc

    def make_gen(child):
        state = {"left": None}
        rng = np.random.default_rng(child)

        def g(m):
            if state["left"] is None or state["left"].shape[0] == 0:
                state["left"] = sqmc.LatinHypercube(d=k, seed=rng).random(pts)
            out, state["left"] = state["left"][:m], state["left"][m:]
            return out

        return g

    _, entropy = seed_key(o.seed)
    seq, r, lo, hi, n, details, rp, ro = _replicated(problem, "lhs", o, make_gen, np.random.SeedSequence(entropy), R,
                                                     first_n=pts, grow="replicates")
    details["points_per_replicate"] = pts
    return sampled_result(problem, "lhs", seq, r, lo, hi, n, entropy=entropy, details=details, position=rp,
                          orientation=ro, notes=("Latin hypercube sampling; interval from independent replicates (Student t)",))


# ----------------------------------------------------------------------------- cv
def cv_statistics(ny: ArrayLike, nc: ArrayLike, nyc: ArrayLike, n: ArrayLike, r_lin: ArrayLike,
                  z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Control-variate statistics of counts, vectorised (the one home of the cv formulas).

    Parameters
    ----------
    ny, nc, nyc, n : array_like
        Samples with the exact pose inside, the first-order pose inside, both, of ``n``
        (broadcast together; counts may be fractional when a caller extrapolates them).
    r_lin : array_like
        ``E[C]``, the first-order reliability.
    z : float
        Two-sided normal quantile of the interval's confidence.

    Returns
    -------
    estimate, half_width, b, vrf, discordant : ndarray
        ``Y_bar - b (C_bar - r_lin)`` with the optimal ``b = cov(Y, C) / var(C)`` (0 when
        ``var(C) = 0``), the statistical half-width ``z sqrt(var(Y - b C) / n)``, ``b``, the
        variance-reduction factor ``var(Y) / var(Y - b C)`` (inf when the residual is 0)
        and the number of discordant samples ``Y != C``. With fewer than 30 discordant
        samples the residual variance is poorly known, so it is floored by the Wilson
        upper limit, at the same confidence, of the discordance rate
        (``var(Y - C) <= P(Y != C)``).
    """
    ny, nc, nyc, n = (np.asarray(a, dtype=float) for a in (ny, nc, nyc, n))
    py, pc, pyc = ny / n, nc / n, nyc / n
    vy = py * (1 - py)
    vc = pc * (1 - pc)
    cov = pyc - py * pc
    pos = vc > 0
    safe_vc = np.where(pos, vc, 1.0)
    b = np.where(pos, cov / safe_vc, 0.0)
    est = py - b * (pc - np.asarray(r_lin, dtype=float))
    resid = np.maximum(vy - np.where(pos, cov * cov / safe_vc, 0.0), 0.0)
    disc = ny + nc - 2 * nyc
    resid = np.where(disc < 30, np.maximum(resid, wilson_bounds(disc, n, z)[1]), resid)
    vrf = np.where(resid > 0, vy / np.where(resid > 0, resid, 1.0), np.inf)
    return est, z * np.sqrt(resid / n), b, vrf, disc


def cv_stats(ny: int, nc: int, nyc: int, n: int, r_lin: float, z: float) -> tuple[float, float, float, float, int]:
    """:func:`cv_statistics` of one set of counts, as Python numbers:
    (estimate, statistical half-width, optimal b, VRF, discordant)."""
    est, hw, b, vrf, disc = cv_statistics(ny, nc, nyc, n, r_lin, z)
    return float(est), float(hw), float(b), float(vrf), int(disc)


@estimator("cv")
def cv(problem: Problem, *, samples: int | None = None, ci_half_width: float | None = None, rel_ci: float | None = None,
       stability: float | bool | None = None, max_samples: int = DEFAULT_MAX, time_budget: float | None = None,
       seed: int | None = 0, confidence: float = 0.95, progress: Progress | None = None,
       baselines: bool = False) -> ReliabilityResult:
    """Control variate from the first-order model, in the same sample.

    ``Y = 1{exact pose in Omega}``, ``C = 1{first-order pose J e in Omega_lin}`` (the
    set :func:`kinrel.reliability.analytic.probability` integrates), ``E[C] = R_lin`` known
    exactly for an all-normal error model. Estimate ``Y_bar - b (C_bar - R_lin)`` with the
    optimal ``b``; the interval is from the regression residual variance (see
    :func:`cv_stats`) plus ``|b|`` times the analytic error bound. Non-normal laws are
    refused (E[C] unknown). Reports the variance-reduction factor
    (``details["variance_reduction"]``).

    Parameters
    ----------
    problem : Problem
    {sampling_options}

    Returns
    -------
    ReliabilityResult
        ``details``: ``r_linear`` (E[C]) and its error, ``b``, ``variance_reduction``,
        ``discordant`` samples (Y != C), ``agreement``, the plain Monte Carlo estimate of
        the same samples and its half-width.
    """
    o = Options.of(locals())
    seq = Sequential("cv", o)
    res, why = first_order_value(problem)
    if res is None:
        raise KinrelError(f"cv: the control variate needs the exact first-order probability, but {why}; use method 'mc' or 'qmc'")
    cp = compiled(problem)
    if not cp.fixed.has_linear:
        raise KinrelError("cv: the domain has no first-order form; use method 'mc'")
    key, entropy = seed_key(o.seed)
    return cv_run(problem, o, seq, cp, key, entropy, r_lin=float(res.reliability), r_err=float(res.error))


#: Samples of :func:`cv`'s first batch (so ``auto``'s pilot of this size is that batch).
CV_FIRST = 4 * BLOCK


def cv_run(problem: Problem, o: Options, seq: Sequential, cp: Compiled, key: np.uint64, entropy: int | None, *,
           r_lin: float, r_err: float, pilot: np.ndarray | None = None) -> ReliabilityResult:
    """The loop of :func:`cv` (validated options, its clock, the compiled problem with a first-order form, the stream,
    E[C] = ``r_lin`` and its error bound ``r_err``).

    ``pilot`` : (blocks, 8) int, optional
        ``count_inside(..., linear=True)`` counts of the samples ``0 .. m - 1`` of the
        same stream: the first batch, not drawn again. With ``m = min(CV_FIRST, samples)``
        the estimate, interval and N are bitwise those of :func:`cv` with the same seed
        (integer counts; only a given ``samples`` larger than ``m`` splits the history).
    """
    z = o.z
    blocks: list[np.ndarray] = []
    n = 0
    tot = np.zeros(8, dtype=np.int64)
    step = min(CV_FIRST, o.samples) if o.samples else CV_FIRST
    warned = False

    def half_estimate() -> float | None:
        h, nh = _first_half(blocks, n)
        return None if h is None else cv_stats(int(h[0]), int(h[1]), int(h[2]), nh, r_lin, z)[0]

    while True:
        if pilot is not None:
            c, pilot = pilot, None
            add = int(c[:, 3].sum())
        else:
            add = (o.samples - n) if o.samples else step
            if o.samples:
                add = min(add, 1 << 24)
            c = count_inside(cp, key, n, add, linear=True)
        blocks.append(c)
        tot += c.sum(axis=0)
        n += add
        est, hw_s, b, vrf, disc = cv_stats(int(tot[0]), int(tot[1]), int(tot[2]), n, r_lin, z)
        hw = hw_s + abs(b) * r_err
        lo, hi = est - hw, est + hw
        seq.record(n, est, lo, hi)
        if o.samples:
            if n >= o.samples:
                break
            continue
        if seq.met(est, lo, hi, half_estimate()) or seq.out_of_budget(n):
            break
        tgt = seq.target_half_width(est)
        if tgt is not None and abs(b) * r_err >= tgt and not warned:
            warned = True
            seq.warn(f"cv: the analytic error bound ({r_err:.2g}) alone exceeds the target half-width {tgt:.2g}")
            break
        # aim from the statistical part only
        tgt_s = (tgt - abs(b) * r_err) if tgt is not None else None
        if tgt_s is not None and tgt_s > 0 and hw_s > 0:
            need = n * (hw_s / tgt_s) ** 2 * 1.1
            step = int(min(max(need - n, 4 * BLOCK), n))
        else:
            step = n
        step = min(step, o.max_samples - n)
        step = int(math.ceil(step / BLOCK) * BLOCK)
        if step <= 0:
            break
    seq.finish(n, est, lo, hi, half_estimate())
    plain_hw = z * math.sqrt(max(tot[0] / n * (1 - tot[0] / n), 1e-300) / n)
    details = {
        "control": "first-order pose (J e) in the first-order domain",
        "r_linear": r_lin,
        "r_linear_error": r_err,
        "b": b,
        "variance_reduction": vrf,
        "discordant": int(disc),
        "agreement": 1.0 - disc / n,
        "plain_mc_estimate": float(tot[0] / n),
        "plain_mc_half_width": plain_hw,
    }
    # the parts from the same samples, each with the same control C (unbiased for any b)
    rp = ro = None
    if all(parts(cp)):
        parts_out = []
        for name, cy, cyc in (("position", 4, 6), ("orientation", 5, 7)):
            e_p, hw_p, b_p, _, _ = cv_stats(int(tot[cy]), int(tot[1]), int(tot[cyc]), n, r_lin, z)
            hw_p += abs(b_p) * r_err
            details[f"{name}_ci"] = (float(max(e_p - hw_p, 0.0)), float(min(e_p + hw_p, 1.0)))
            parts_out.append(float(min(max(e_p, 0.0), 1.0)))
        rp, ro = parts_out
    return sampled_result(problem, "cv", seq, est, lo, hi, n, entropy=entropy, details=details, position=rp,
                          orientation=ro,
                          notes=("control variate: exact kinematics with the first-order model in the same sample; "
                                 "interval includes the analytic error bound",))
