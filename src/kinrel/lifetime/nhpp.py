"""Power-law NHPP (Crow-AMSAA, MIL-HDBK-189) of one repairable system.

The cumulative operating hours at successive failures of *one* repaired system form a
point process. With a trend (wear-out, reliability growth) the times between failures
are neither independent nor identically distributed, and the model is a non-homogeneous
Poisson process, here the power law: expected number of failures ``N(t) = lam * t**beta``
(:func:`fit_power_law`). Trend tests (:func:`laplace_test`, :func:`mil_hdbk_189_test`),
Crow's goodness of fit (:func:`cramer_von_mises`), plot data and simulation. Times in
hours.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats

from kinrel._core.display import estimate, field_item, parameter_frame, summary
from kinrel._core.validation import (
    KinrelError,
    as_float_array,
    check_choice,
    check_positive,
    check_probability,
)
from kinrel.lifetime._records import settle_record
from kinrel.lifetime.logs import FailureLog

__all__ = [
    "TrendTest",
    "laplace_test",
    "mil_hdbk_189_test",
    "PowerLawFit",
    "fit_power_law",
    "CramerVonMises",
    "cramer_von_mises",
    "NHPPPlotData",
    "nhpp_plot_data",
    "plot_nhpp",
    "simulate_power_law",
]


def _event_times(failure_times, end_time):
    t = np.sort(as_float_array(failure_times, "failure_times", ndim_min=1).reshape(-1))
    if t.size == 0:
        raise KinrelError("failure_times: expected at least one failure, got none")
    if t[0] <= 0:
        raise KinrelError(f"failure_times: expected cumulative hours > 0, got {t[0]:g}")
    if end_time is None:
        end = float(t[-1])
    else:
        end = check_positive(end_time, "end_time")
        if end < t[-1]:
            raise KinrelError(f"end_time: expected >= the last failure ({t[-1]:g} h), got {end:g}")
    truncation = "time" if end > t[-1] else "failure"
    return t, end, truncation


def _from_log(source, end_time):
    if isinstance(source, FailureLog):
        if source.kind != "repairable":
            raise KinrelError("log: expected a repairable-system log (kind='repairable') for an NHPP, "
                              "got a lives log; fit component lives with a Weibull distribution instead (kinrel weibull --kind lives)")
        return source.failure_hours, (source.end_hours if end_time is None else end_time)
    return source, end_time


@summary("name", "statistic", "p_value", "df", "direction")
@dataclass(frozen=True)
class TrendTest:
    """A test of H0: constant failure intensity (HPP) against a monotone trend.

    Attributes
    ----------
    name : str
    statistic : float
    p_value : float
        Two-sided.
    df : int or None
        Degrees of freedom of a chi-square statistic.
    direction : {"increasing", "decreasing", "none"}
        Direction indicated by the statistic (regardless of significance).
    """

    name: str
    statistic: float
    p_value: float
    df: int | None
    direction: str

    def conclusion(self, alpha: float = 0.05) -> str:
        alpha = check_probability(alpha, "alpha")
        if self.p_value < alpha:
            what = ("failures are becoming more frequent (deterioration)" if self.direction == "increasing"
                    else "failures are becoming less frequent (reliability growth)")
            return f"{self.name}: significant trend at {alpha:g} (p = {self.p_value:.3g}): {what}"
        return (f"{self.name}: no significant trend at {alpha:g} (p = {self.p_value:.3g}); "
                "a constant failure rate is not rejected")


def laplace_test(failure_times, end_time=None) -> TrendTest:
    """Laplace trend test for one repairable system.

    Time-truncated at T: ``U = (sum t_i - n T / 2) / (T sqrt(n / 12))``; failure-truncated
    the last failure plays T and is left out (n - 1 terms). U is approximately N(0, 1)
    under a constant intensity; U > 0 means an increasing intensity.

    Parameters
    ----------
    failure_times : array_like, shape (n,) or FailureLog
        Cumulative hours at failures.
    end_time : float, optional
        End of observation; default the last failure (failure-truncated).

    Returns
    -------
    TrendTest
    """
    failure_times, end_time = _from_log(failure_times, end_time)
    t, end, trunc = _event_times(failure_times, end_time)
    if trunc == "failure":
        t = t[:-1]
    m = t.size
    if m < 1:
        raise KinrelError("failure_times: the Laplace test needs at least 2 failures when failure-truncated, got 1 "
                          "(give the end of observation: a last censored row, or end_time / --end-time)")
    u = (t.sum() - m * end / 2) / (end * math.sqrt(m / 12))
    p = 2 * stats.norm.sf(abs(u))
    return TrendTest("Laplace test", float(u), float(p), None,
                     "increasing" if u > 0 else "decreasing" if u < 0 else "none")


def _power_law_sum(t, end, trunc):
    s = np.log(end / t)
    return (s[:-1] if trunc == "failure" else s).sum()


def mil_hdbk_189_test(failure_times, end_time=None) -> TrendTest:
    """MIL-HDBK-189 trend test: ``2 n / beta_hat = 2 sum ln(T / t_i)`` is chi-square
    with 2n (time-truncated) or 2(n - 1) (failure-truncated) degrees of freedom under a
    constant intensity. Small values mean an increasing intensity (beta > 1).

    Parameters and returns as :func:`laplace_test`.
    """
    failure_times, end_time = _from_log(failure_times, end_time)
    t, end, trunc = _event_times(failure_times, end_time)
    n = t.size
    df = 2 * n if trunc == "time" else 2 * (n - 1)
    if df < 2:
        raise KinrelError("failure_times: the MIL-HDBK-189 test needs at least 2 failures when failure-truncated")
    stat = 2 * _power_law_sum(t, end, trunc)
    p = 2 * min(stats.chi2.cdf(stat, df), stats.chi2.sf(stat, df))
    return TrendTest("MIL-HDBK-189 test", float(stat), float(min(p, 1.0)), df,
                     "increasing" if stat < df else "decreasing" if stat > df else "none")


@summary(estimate("beta", "beta", ci="beta_ci", level="confidence", fmt="g"), "lam", "beta_unbiased", "n_failures",
         field_item("end_time", "end_h"), "truncation")
@dataclass(frozen=True)
class PowerLawFit:
    """Power-law NHPP (Crow-AMSAA) fitted to one repairable system.

    Expected cumulative failures ``N(t) = lam * t**beta``; intensity
    ``u(t) = lam * beta * t**(beta - 1)`` (failures per hour); instantaneous MTBF ``1/u(t)``.

    Attributes
    ----------
    beta, lam : float
        Maximum-likelihood estimates (lam in failures / hour**beta).
    beta_unbiased : float
        ``(n - 2)/n * beta`` (failure-truncated) or ``(n - 1)/n * beta`` (time-truncated).
    beta_ci : tuple of float
        Exact chi-square interval (conditional on n) at ``confidence``.
    n_failures : int
    end_time : float
        T, the end of observation (hours).
    truncation : {"time", "failure"}
    loglik : float
    confidence : float
    """

    beta: float
    lam: float
    beta_unbiased: float
    beta_ci: tuple[float, float]
    n_failures: int
    end_time: float
    truncation: Literal["time", "failure"]
    loglik: float
    confidence: float = 0.95

    def __post_init__(self):
        settle_record(self, positive=("beta", "lam", "end_time"), intervals=("beta_ci",))
        check_choice(self.truncation, "truncation", ("time", "failure"))

    def to_dataframe(self):
        """The parameters as a ``pandas.DataFrame`` (needs pandas): rows ``beta`` (with its
        interval at ``confidence``), ``beta_unbiased`` and ``lam`` (failures / hour**beta);
        columns ``parameter``, ``unit``, ``estimate``, ``std_error`` (NaN), ``ci_low``, ``ci_high``."""
        return parameter_frame("PowerLawFit", ("beta", "beta_unbiased", "lam"), (self.beta, self.beta_unbiased, self.lam),
                               units=("", "", "1/h^beta"), ci_low=(self.beta_ci[0], None, None),
                               ci_high=(self.beta_ci[1], None, None))

    def expected_failures(self, t):
        """N(t) = lam t**beta; same shape as t."""
        t = np.maximum(as_float_array(t, "t"), 0.0)
        return self.lam * t**self.beta

    def intensity(self, t):
        """u(t) = lam beta t**(beta - 1) (per hour); same shape as t."""
        t = as_float_array(t, "t")
        return self.lam * self.beta * t ** (self.beta - 1)

    def instantaneous_mtbf(self, t):
        """1 / u(t) (hours); same shape as t."""
        return 1.0 / self.intensity(t)

    def cumulative_mtbf(self, t):
        """t / N(t) (hours); same shape as t."""
        t = as_float_array(t, "t")
        return t / self.expected_failures(t)


def fit_power_law(failure_times, end_time=None, *, confidence: float = 0.95) -> PowerLawFit:
    """Maximum-likelihood power-law NHPP for a single repairable system.

    Time-truncated at T (> last failure): ``beta = n / sum_{i=1..n} ln(T/t_i)``;
    failure-truncated (T = t_n): ``beta = n / sum_{i=1..n-1} ln(t_n/t_i)``; in both
    ``lam = n / T**beta``. The interval uses ``2 n beta / beta_hat ~ chi2(df)`` with
    df = 2n (time) or 2(n - 1) (failure truncation).

    Parameters
    ----------
    failure_times : array_like, shape (n,) or FailureLog
        Cumulative operating hours at the failures.
    end_time : float, optional
        End of observation T; default the last failure (or the log's end).
    confidence : float

    Returns
    -------
    PowerLawFit
    """
    confidence = check_probability(confidence, "confidence")
    failure_times, end_time = _from_log(failure_times, end_time)
    t, end, trunc = _event_times(failure_times, end_time)
    n = t.size
    if trunc == "failure" and n < 3:
        raise KinrelError(f"failure_times: a failure-truncated power-law fit needs at least 3 failures, got {n}")
    s = _power_law_sum(t, end, trunc)
    if s <= 0:
        raise KinrelError("failure_times: all failures at the end of observation; beta cannot be estimated")
    beta = n / s
    lam = n / end**beta
    df = 2 * n if trunc == "time" else 2 * (n - 1)
    a = 1 - confidence
    ci = (beta * stats.chi2.ppf(a / 2, df) / (2 * n), beta * stats.chi2.ppf(1 - a / 2, df) / (2 * n))
    unbiased = beta * ((n - 2) / n if trunc == "failure" else (n - 1) / n)
    ll = n * math.log(lam * beta) + (beta - 1) * np.log(t).sum() - lam * end**beta
    return PowerLawFit(float(beta), float(lam), float(unbiased), ci, n, end, trunc, float(ll), confidence)


@summary()
@dataclass(frozen=True)
class CramerVonMises:
    """Crow's Cramér–von Mises goodness-of-fit statistic for the power law.

    ``C2 = 1/(12 M) + sum_i (z_i**beta_bar - (2i - 1)/(2M))**2`` with ``z_i = t_i / T``,
    M = n (time) or n - 1 (failure truncation), beta_bar the unbiased estimate. The
    statistic's null distribution does not depend on beta; the p-value is by simulation
    (``n_sim`` samples, ``seed``). Large C2 (small p) rejects the power law.
    """

    statistic: float
    p_value: float
    m: int
    n_sim: int


def _cvm_stat(z, beta_bar):
    m = z.shape[-1]
    i = np.arange(1, m + 1)
    return 1 / (12 * m) + ((z**beta_bar[..., None] - (2 * i - 1) / (2 * m)) ** 2).sum(-1)


def cramer_von_mises(failure_times, end_time=None, *, n_sim: int = 4000, seed: int | None = 0) -> CramerVonMises:
    """Goodness of fit of the power-law NHPP (see :class:`CramerVonMises`).

    Parameters
    ----------
    failure_times : array_like, shape (n,) or FailureLog
    end_time : float, optional
    n_sim : int
        Monte Carlo samples for the p-value (a long log gets fewer: at most 5e7 draws in all; the result's
        ``n_sim`` is the number used).
    seed : int or numpy.random.Generator, optional

    Returns
    -------
    CramerVonMises
    """
    failure_times, end_time = _from_log(failure_times, end_time)
    t, end, trunc = _event_times(failure_times, end_time)
    z = (t[:-1] if trunc == "failure" else t) / end
    m = z.size
    if m < 2:
        raise KinrelError(f"failure_times: the Cramér–von Mises test needs M >= 2 failure times, got {m}")
    n_sim = int(check_positive(n_sim, "n_sim"))

    def beta_bar(zz):
        return (m - 1) / (-np.log(zz)).sum(-1)

    stat = float(_cvm_stat(z, np.asarray(beta_bar(z))))
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed < 0:
        raise KinrelError(f"seed: expected an integer >= 0 or None, got {seed}")
    rng = np.random.default_rng(seed)
    # bounded work and memory: at most _CVM_DRAWS uniform draws in all (n_sim shrinks for a long log; the
    # result records the n_sim used), simulated in blocks of _CVM_BLOCK values (the same stream as one block)
    n_sim = max(min(n_sim, _CVM_DRAWS // m), min(n_sim, 200))
    exceed = 0
    rows = max(1, _CVM_BLOCK // m)
    for start in range(0, n_sim, rows):
        zs = np.sort(rng.random((min(rows, n_sim - start), m)), axis=1)  # beta = 1 without loss of generality
        exceed += int(np.count_nonzero(_cvm_stat(zs, beta_bar(zs)) >= stat))
    p = (1 + exceed) / (n_sim + 1)
    return CramerVonMises(stat, float(p), m, n_sim)


#: the Cramér–von Mises simulation: at most this many draws in all, this many values in memory at once
_CVM_DRAWS = 50_000_000
_CVM_BLOCK = 2_000_000


@summary()
@dataclass(frozen=True)
class NHPPPlotData:
    """Data for a cumulative-failure plot and an intensity plot (the paper's Figure 14).

    Attributes
    ----------
    event_times : ndarray, shape (n,)
        Failure times, sorted; the observed count is ``observed_count`` (1..n).
    observed_count : ndarray, shape (n,)
    grid : ndarray, shape (m,)
        Time grid from 0 to T.
    expected_count : ndarray, shape (m,)
        Fitted N(t) on the grid.
    intensity : ndarray, shape (m,)
        Fitted u(t) on the grid (the grid starts at T/m, not 0, where u may be infinite).
    bin_edges : ndarray, shape (b + 1,)
    bin_intensity : ndarray, shape (b,)
        Failures per hour observed in each bin (a histogram estimate to plot against u(t)).
    """

    event_times: np.ndarray
    observed_count: np.ndarray
    grid: np.ndarray
    expected_count: np.ndarray
    intensity: np.ndarray
    bin_edges: np.ndarray
    bin_intensity: np.ndarray


def nhpp_plot_data(failure_times, fit: PowerLawFit, *, n_grid: int = 200, n_bins: int = 6) -> NHPPPlotData:
    """Observed and fitted cumulative failures and intensity.

    Parameters
    ----------
    failure_times : array_like, shape (n,) or FailureLog
    fit : PowerLawFit
    n_grid, n_bins : int

    Returns
    -------
    NHPPPlotData
    """
    failure_times, _ = _from_log(failure_times, None)
    t = np.sort(as_float_array(failure_times, "failure_times", ndim_min=1).reshape(-1))
    end = fit.end_time
    grid = np.linspace(end / n_grid, end, int(n_grid))
    edges = np.linspace(0.0, end, int(n_bins) + 1)
    counts, _ = np.histogram(t, bins=edges)
    return NHPPPlotData(t, np.arange(1, t.size + 1), grid, fit.expected_failures(grid),
                        fit.intensity(grid), edges, counts / np.diff(edges))


def plot_nhpp(ax_count, data: NHPPPlotData, ax_intensity=None):
    """Draw cumulative failures (and optionally intensity) on matplotlib Axes."""
    ax_count.step(np.concatenate([[0.0], data.event_times]),
                  np.concatenate([[0], data.observed_count]), where="post", label="observed")
    ax_count.plot(data.grid, data.expected_count, "-", label="power law N(t)")
    ax_count.set_xlabel("operating hours")
    ax_count.set_ylabel("cumulative failures")
    ax_count.legend()
    if ax_intensity is not None:
        ax_intensity.stairs(data.bin_intensity, data.bin_edges, label="observed (binned)")
        ax_intensity.plot(data.grid, data.intensity, "-", label="power law u(t)")
        ax_intensity.set_xlabel("operating hours")
        ax_intensity.set_ylabel("failures per hour")
        ax_intensity.legend()
    return ax_count


def simulate_power_law(lam: float, beta: float, end_time: float, *, seed: int | None = 0) -> np.ndarray:
    """Failure times of a power-law NHPP observed on (0, end_time] (time-truncated).

    The count is Poisson(lam T**beta); given the count, ``t = T U**(1/beta)`` with U
    uniform, sorted.

    Returns
    -------
    ndarray, shape (n,)
        Sorted failure times (n may be 0).
    """
    lam = check_positive(lam, "lam")
    beta = check_positive(beta, "beta")
    end = check_positive(end_time, "end_time")
    rng = np.random.default_rng(seed)
    n = rng.poisson(lam * end**beta)
    return np.sort(end * rng.random(n) ** (1.0 / beta))
