"""Confidence intervals and the sequential stopping rule shared by the sampling estimators.

The options they take are :class:`kinrel.reliability.options.Options`. A target that is
not reached within ``max_samples``/``time_budget`` gives a :class:`~kinrel.KinrelWarning`
saying what was reached, and the same text in the result's ``warnings``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.quantiles import normal_quantile
from kinrel._core.timing import Stopwatch
from kinrel._core.validation import KinrelWarning
from kinrel.reliability.options import Options


# ----------------------------------------------------------------------------- intervals
def wilson_bounds(k: ArrayLike, n: ArrayLike, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score bounds of binomial proportions, vectorised: ``k`` successes of ``n`` at quantile ``z``.

    Parameters
    ----------
    k, n : array_like
        Counts (broadcast together); ``n > 0``.
    z : float
        Normal quantile of the two-sided level (:func:`normal_quantile`).

    Returns
    -------
    lo, hi : ndarray
        Bounds clipped to [0, 1], valid near 0 and 1.
    """
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return np.maximum(0.0, c - h), np.minimum(1.0, c + h)


def wilson(k: int, n: int, conf: float) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion at confidence ``conf`` (valid near 0 and 1)."""
    if n <= 0:
        return 0.0, 1.0
    lo, hi = wilson_bounds(k, n, normal_quantile(conf))
    return float(lo), float(hi)


def clopper_pearson(k: int, n: int, conf: float) -> tuple[float, float]:
    """Exact (conservative) binomial interval."""
    from scipy import stats  # lazy: scipy.stats costs ~0.7 s to import

    a = 1 - conf
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def t_interval(values: ArrayLike, conf: float) -> tuple[float, float, float]:
    """(mean, low, high) of replicate estimates with a Student-t interval."""
    v = np.asarray(values, dtype=float)
    m = float(v.mean())
    if v.size < 2:
        return m, 0.0, 1.0
    s = float(v.std(ddof=1))
    from scipy import stats

    t = float(stats.t.ppf(0.5 + 0.5 * conf, v.size - 1))
    h = t * s / math.sqrt(v.size)
    return m, m - h, m + h


# ----------------------------------------------------------------------------- loop
class Sequential:
    """Bookkeeping of one sequential estimate: history, targets, budget, warnings, its time.

    The clock starts here: :attr:`elapsed` is the work since then, :attr:`setup` the one-time
    set-up met since then (loading kernels; what the estimator wraps in
    :func:`~kinrel._core.timing.setup_section`, e.g. compiling the problem).
    """

    def __init__(self, method: str, opts: Options):
        self.method = method
        self.opts = opts
        self.clock = Stopwatch()
        self.history: list[tuple] = []
        self.warnings: list[str] = []
        self.converged = False

    @property
    def elapsed(self) -> float:
        """Seconds of work since the start (set-up excluded)."""
        return self.clock.elapsed

    @property
    def setup(self) -> float:
        """Seconds of one-time set-up since the start."""
        return self.clock.setup

    def record(self, n: int, r: float, lo: float, hi: float, fraction: float | None = None) -> None:
        self.history.append((int(n), float(r), float(lo), float(hi)))
        if self.opts.progress is not None:
            if fraction is None:
                fraction = self.fraction(n, r, lo, hi)
            self.opts.progress(
                {"samples": int(n), "reliability": float(r), "half_width": 0.5 * (hi - lo), "fraction": float(min(1.0, fraction))}
            )

    def fraction(self, n: int, r: float, lo: float, hi: float) -> float:
        o = self.opts
        if o.samples is not None:
            return n / o.samples
        hw = 0.5 * (hi - lo)
        fr = [n / o.max_samples]
        tgt = self.target_half_width(r)
        if tgt is not None and hw > 0:
            fr.append(min(1.0, (tgt / hw) ** 2))
        elif tgt is not None:
            fr.append(1.0)
        if o.time_budget:
            fr.append(self.clock.wall / o.time_budget)
        return max(fr)

    def target_half_width(self, r: float) -> float | None:
        """The half-width that meets every requested interval target at estimate r."""
        o = self.opts
        t = []
        if o.ci_half_width is not None:
            t.append(o.ci_half_width)
        if o.rel_ci is not None:
            t.append(o.rel_ci * max(1.0 - r, 0.0))
        return min(t) if t else None

    def met(self, r: float, lo: float, hi: float, r_half: float | None = None) -> bool:
        """Whether the interval (and stability) targets hold."""
        o = self.opts
        hw = 0.5 * (hi - lo)
        tgt = self.target_half_width(r)
        ok = True
        if tgt is not None:
            ok = hw <= tgt and (o.rel_ci is None or r < 1.0)
        if o.stability is not None:
            ok = ok and r_half is not None and r > 0 and abs(r - r_half) / r <= o.stability
        return ok

    def out_of_budget(self, n: int) -> bool:
        o = self.opts
        return n >= o.max_samples or (o.time_budget is not None and self.clock.wall >= o.time_budget)

    def next_size(self, n: int, r: float, lo: float, hi: float, *, minimum: int, variance_scaled: bool = True) -> int:
        """Samples to add: aim at the target from the current variance (at most doubling)."""
        hw = 0.5 * (hi - lo)
        tgt = self.target_half_width(r)
        add = n
        if variance_scaled and tgt is not None and tgt > 0 and hw > 0:
            need = n * (hw / tgt) ** 2 * 1.1
            add = int(min(max(need - n, minimum), n))
        add = max(add, minimum)
        if self.opts.time_budget is not None and n > 0:
            rate = n / max(self.elapsed, 1e-9)
            left = (self.opts.time_budget - self.clock.wall) * rate  # the budget is wall clock
            add = int(max(minimum, min(add, left)))
        return int(min(add, self.opts.max_samples - n))

    def finish(self, n: int, r: float, lo: float, hi: float, r_half: float | None = None) -> None:
        """Decide convergence and emit the warning when a target was not reached."""
        o = self.opts
        if o.samples is not None:
            self.converged = True
            return
        self.converged = self.met(r, lo, hi, r_half)
        if not self.converged:
            hw = 0.5 * (hi - lo)
            why = []
            if n >= o.max_samples:
                why.append(f"max_samples = {o.max_samples:,}")
            if o.time_budget is not None and self.clock.wall >= o.time_budget:
                why.append(f"time_budget = {o.time_budget:g} s")
            tgt = self.target_half_width(r)
            want = []
            if o.ci_half_width is not None:
                want.append(f"half-width {o.ci_half_width:.3g}")
            if o.rel_ci is not None:
                want.append(f"relative half-width {o.rel_ci:.3g} on 1 - R")
            if o.stability is not None:
                want.append(f"stability {o.stability:.3g}")
            rel = f" (relative {hw / (1 - r):.3g} on 1 - R)" if r < 1 else ""
            msg = (
                f"{self.method}: target ({', '.join(want)}) not reached within {' and '.join(why) or 'the budget'}; "
                f"reached N = {n:,}, R = {r:.6g}, {100 * o.confidence:g}% interval [{lo:.6g}, {hi:.6g}], half-width {hw:.3g}{rel}"
            )
            if tgt is not None and tgt <= 0:
                msg += "; no failures were seen, so a relative target on 1 - R cannot be met"
            self.warn(msg)

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)
        warnings.warn(msg, KinrelWarning, stacklevel=4)
