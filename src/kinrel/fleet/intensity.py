"""Failure intensity over a fleet: Nelson's mean cumulative function and a test of one shared intensity.

Each robot is a repairable system observed from 0 to its end of observation ``T_i``
(operating hours) with failures at ``t_i1 <= t_i2 <= ...``.

* :func:`mean_cumulative_function` — Nelson's non-parametric MCF
  ``M(t) = sum_{u <= t} d(u) / r(u)`` (``d``: failures at time ``u`` over the fleet, ``r``:
  robots still observed at ``u``, i.e. ``T_i >= u``), with the robust variance of Lawless and
  Nadeau (1995), ``Var M(t) = sum_i [sum_{u <= t} delta_i(u)/r(u) (d_i(u) - d(u)/r(u))]^2``, and
  Nelson's normal-approximation bounds ``M ± z sqrt(Var)`` (lower bound clipped at 0).
* :func:`shared_intensity_test` — a likelihood-ratio test of H0: every robot follows the same
  power-law NHPP (Crow-AMSAA, ``N(t) = lam t**beta``) against one ``(lam_i, beta_i)`` per
  robot: ``2 (l_separate - l_common)`` is asymptotically chi-square with ``2 (k - 1)`` degrees
  of freedom (k robots). Both fits maximise the likelihood of each robot observed on
  ``[0, T_i]`` (per robot the closed form of :func:`kinrel.lifetime.fit_power_law`'s time
  truncation, ``beta_i = n_i / sum ln(T_i / t_ij)``; the common fit by a profile in beta).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import optimize
from scipy.special import chdtrc

from kinrel._core.quantiles import normal_quantile
from kinrel._core.validation import KinrelError, as_float_array, check_probability

__all__ = ["MeanCumulativeFunction", "mean_cumulative_function", "SharedIntensityTest", "shared_intensity_test"]


def _systems(failure_times: Sequence, end_times) -> tuple[list[np.ndarray], np.ndarray]:
    ends = as_float_array(end_times, "end_times", ndim_min=1).reshape(-1)
    if len(failure_times) != ends.size:
        raise KinrelError(f"end_times: expected one end of observation per system ({len(failure_times)}), got {ends.size}")
    if ends.size == 0:
        raise KinrelError("failure_times: expected at least one system, got none")
    out = []
    for i, (ft, end) in enumerate(zip(failure_times, ends)):
        t = np.sort(as_float_array(ft, f"failure_times[{i}]").reshape(-1))
        if end <= 0:
            raise KinrelError(f"end_times[{i}]: expected hours > 0, got {end:g}")
        if t.size and (t[0] <= 0 or t[-1] > end):
            raise KinrelError(f"failure_times[{i}]: expected failures in (0, {end:g}] h, got {t[0]:g} .. {t[-1]:g}")
        out.append(t)
    return out, ends


@dataclass(frozen=True)
class MeanCumulativeFunction:
    """Nelson's MCF at the distinct failure times.

    Attributes
    ----------
    times : ndarray, shape (m,)
        Distinct failure times (hours).
    mcf, variance, lower, upper : ndarray, shape (m,)
        M(t) just after each time, its robust variance and the normal-approximation bounds.
    at_risk : ndarray of int, shape (m,)
        Systems observed at each time.
    events : ndarray of int, shape (m,)
        Failures at each time (all systems).
    confidence : float
    n_systems : int
    """

    times: np.ndarray
    mcf: np.ndarray
    variance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    at_risk: np.ndarray
    events: np.ndarray
    confidence: float
    n_systems: int

    def __call__(self, t) -> np.ndarray:
        """M(t) (right-continuous step function); same shape as t."""
        t = as_float_array(t, "t")
        j = np.searchsorted(self.times, t, side="right")
        return np.concatenate([[0.0], self.mcf])[j]

    def to_dict(self) -> dict:
        return {"times_h": self.times, "mcf": self.mcf, "lower": self.lower, "upper": self.upper,
                "at_risk": self.at_risk, "events": self.events, "confidence": self.confidence,
                "n_systems": self.n_systems}


def mean_cumulative_function(failure_times: Sequence, end_times, *, confidence: float = 0.95) -> MeanCumulativeFunction:
    """Nelson's MCF of several repairable systems with the Lawless-Nadeau variance.

    Parameters
    ----------
    failure_times : sequence of array_like
        One array of failure hours per system (may be empty).
    end_times : array_like, shape (k,)
        End of observation of each system (hours, >= its last failure).
    confidence : float

    Returns
    -------
    MeanCumulativeFunction
    """
    confidence = check_probability(confidence, "confidence")
    systems, ends = _systems(failure_times, end_times)
    k = ends.size
    owner = np.concatenate([np.full(t.size, i) for i, t in enumerate(systems)] + [np.empty(0, int)]).astype(int)
    allt = np.concatenate(systems + [np.empty(0)])
    u, inv = np.unique(allt, return_inverse=True)
    m = u.size
    d = np.bincount(inv, minlength=m).astype(float)
    r = k - np.searchsorted(np.sort(ends), u, side="left")  # systems with T_i >= u
    mcf = np.cumsum(d / r)
    # Var M(u_j) = sum_i S_i^2, S_i = own_i - A(min(u_j, T_i)), own_i = sum of d_i(u)/r(u) over i's events,
    # A(t) = sum_{u <= t} d(u)/r(u)^2. Kept as sums over the systems still observed (P1 = sum own_i,
    # P2 = sum own_i^2) plus the frozen squares F of those that left: one pass, O(events + systems).
    order = np.lexsort((owner, inv))
    by_end = np.argsort(ends, kind="stable")
    own = np.zeros(k)
    var = np.empty(m)
    p1 = p2 = frozen = a_cum = 0.0
    nxt = 0  # next system (by end time) to leave
    e = 0  # position in the events sorted by time
    for j in range(m):
        while nxt < k and ends[by_end[nxt]] < u[j]:
            i = by_end[nxt]
            frozen += (own[i] - a_cum) ** 2
            p1 -= own[i]
            p2 -= own[i] ** 2
            nxt += 1
        a_cum += d[j] / r[j] ** 2
        while e < order.size and inv[order[e]] == j:
            i = owner[order[e]]
            new = own[i] + 1.0 / r[j]
            p1 += new - own[i]
            p2 += new * new - own[i] * own[i]
            own[i] = new
            e += 1
        var[j] = max(frozen + p2 - 2 * a_cum * p1 + r[j] * a_cum**2, 0.0)
    z = normal_quantile(confidence)
    half = z * np.sqrt(var)
    return MeanCumulativeFunction(u, mcf, var, np.maximum(mcf - half, 0.0), mcf + half, r.astype(int), d.astype(int),
                                  confidence, k)


@dataclass(frozen=True)
class SharedIntensityTest:
    """Likelihood-ratio test of one power-law intensity shared by all systems.

    Attributes
    ----------
    statistic : float
        ``2 (loglik_separate - loglik_common)``.
    df : int
        ``2 (k - 1)``.
    p_value : float
        Chi-square upper tail.
    beta, lam : float
        The common fit (lam in failures / hour**beta).
    beta_i, lam_i : ndarray, shape (k,)
        The per-system fits (NaN for a system without failures: its supremum is at lam = 0).
    loglik_common, loglik_separate : float
    n_failures : ndarray of int, shape (k,)
    note : str
        A caution when some system has fewer than 2 failures (the chi-square approximation is
        then doubtful), else empty.
    """

    statistic: float
    df: int
    p_value: float
    beta: float
    lam: float
    beta_i: np.ndarray
    lam_i: np.ndarray
    loglik_common: float
    loglik_separate: float
    n_failures: np.ndarray
    note: str = ""

    def conclusion(self, alpha: float = 0.05) -> str:
        alpha = check_probability(alpha, "alpha")
        if self.p_value < alpha:
            return (f"the robots do not share one failure intensity (LR = {self.statistic:.3g}, df = {self.df}, "
                    f"p = {self.p_value:.3g} < {alpha:g})")
        return (f"one shared intensity is not rejected (LR = {self.statistic:.3g}, df = {self.df}, p = {self.p_value:.3g}): "
                f"beta = {self.beta:.3g}")

    def to_dict(self) -> dict:
        return {"statistic": self.statistic, "df": self.df, "p_value": self.p_value, "beta": self.beta, "lam": self.lam,
                "beta_i": self.beta_i, "lam_i": self.lam_i, "loglik_common": self.loglik_common,
                "loglik_separate": self.loglik_separate, "n_failures": self.n_failures, "note": self.note,
                "conclusion": self.conclusion()}


def _loglik(n, slog, end, lam, beta):
    """Power-law NHPP log-likelihood of one system observed on [0, end] (time truncated)."""
    return n * math.log(lam * beta) + (beta - 1) * slog - lam * end**beta if n else -lam * end**beta


def shared_intensity_test(failure_times: Sequence, end_times) -> SharedIntensityTest:
    """Do the systems share one power-law NHPP? Likelihood-ratio test (see the module docstring).

    Parameters
    ----------
    failure_times : sequence of array_like
        One array of failure hours per system (k >= 2 systems, at least 2 failures in all).
    end_times : array_like, shape (k,)

    Returns
    -------
    SharedIntensityTest
    """
    systems, ends = _systems(failure_times, end_times)
    k = ends.size
    if k < 2:
        raise KinrelError(f"failure_times: expected at least 2 systems to compare, got {k}")
    n = np.array([s.size for s in systems])
    total = int(n.sum())
    if total < 2:
        raise KinrelError(f"failure_times: expected at least 2 failures over the systems, got {total}")
    slog = np.array([np.log(s).sum() for s in systems])
    logend = np.log(ends)
    beta_i = np.full(k, np.nan)
    lam_i = np.full(k, np.nan)
    ll_sep = 0.0
    for i in range(k):
        if n[i] == 0:
            continue  # sup over lam of -lam T^beta is 0 (lam -> 0)
        s = n[i] * logend[i] - slog[i]  # sum ln(T / t_ij)
        if s <= 0:
            raise KinrelError(f"failure_times[{i}]: every failure at the end of observation; beta cannot be estimated")
        beta_i[i] = n[i] / s
        lam_i[i] = n[i] / ends[i] ** beta_i[i]
        ll_sep += _loglik(n[i], slog[i], ends[i], lam_i[i], beta_i[i])
    big_s = float(slog.sum())

    def score(beta):  # d/d beta of the profile log-likelihood (lam = N / sum T^beta)
        w = np.exp(beta * (logend - logend.max()))
        return total / beta + big_s - total * float((w * logend).sum() / w.sum())

    lo, hi = 1e-6, 1.0
    while score(hi) > 0 and hi < 1e6:
        hi *= 2
    if score(hi) > 0:
        raise KinrelError("failure_times: the common beta is unbounded (every failure at the end of observation)")
    beta = float(optimize.brentq(score, lo, hi, xtol=1e-12, rtol=1e-12))
    lam = total / float(np.sum(ends**beta))
    ll_com = sum(_loglik(n[i], slog[i], ends[i], lam, beta) for i in range(k))
    stat = max(2.0 * (ll_sep - ll_com), 0.0)
    df = 2 * (k - 1)
    few = int((n < 2).sum())
    note = (f"{few} of {k} robots have fewer than 2 failures: the chi-square approximation is doubtful" if few else "")
    return SharedIntensityTest(float(stat), df, float(chdtrc(df, stat)), beta, float(lam), beta_i, lam_i,
                               float(ll_com), float(ll_sep), n, note)
