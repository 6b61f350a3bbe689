"""Planning with the degradation model: when to recalibrate, and R(t) with a forecast interval.

Given Σq(t) (:class:`kinrel.lifetime.degradation.CovarianceDegradation`, with its γ and
reset mode) and any ``reliability(sigma_q) -> float``: :func:`recalibration_schedule`
calibrates each time R(t) reaches R_min; :func:`forecast_reliability` propagates the
standard error of the fitted gain β into an interval on R(t).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from scipy.special import ndtr

from kinrel._core.display import dataframe, field_item, summary
from kinrel._core.quantiles import normal_quantile
from kinrel._core.validation import (
    KinrelError,
    as_float_array,
    check_choice,
    check_nonnegative,
    check_positive,
    check_probability,
)
from kinrel.lifetime.degradation import (
    CovarianceDegradation,
    ReliabilityFn,
    _r_of,
    first_crossing,
    reliability_curve,
)

__all__ = ["CalibrationSchedule", "recalibration_schedule", "ReliabilityForecast", "forecast_reliability"]


@summary(field_item(lambda s: s.times.size, "calibrations"), field_item(lambda s: float(s.times[0]) if s.times.size else None, "first_h"),
         field_item("r_min", "r_min", fmt="prob"), field_item("horizon", "horizon_h"), "reset")
@dataclass(frozen=True)
class CalibrationSchedule:
    """Calibrations that keep R(t) >= r_min up to a horizon.

    Attributes
    ----------
    times : ndarray, shape (m,)
        Calibration times (hours); each is the time R reaches r_min.
    intervals : ndarray, shape (m,)
        Time since the previous calibration (the first: since t = 0).
    r_after : ndarray, shape (m,)
        R just after each calibration.
    r_min, gamma, horizon : float
    reset : str
    """

    times: np.ndarray
    intervals: np.ndarray
    r_after: np.ndarray
    r_min: float
    gamma: float
    horizon: float
    reset: str

    def to_dataframe(self):
        """One row per calibration (needs pandas): ``calibration`` (1, 2, ...), ``time_h``, ``interval_h``, ``r_after``."""
        return dataframe({"calibration": np.arange(1, self.times.size + 1), "time_h": self.times,
                          "interval_h": self.intervals, "r_after": self.r_after}, "CalibrationSchedule")


def recalibration_schedule(
    model: CovarianceDegradation,
    reliability: ReliabilityFn,
    r_min: float,
    *,
    horizon: float,
    max_events: int = 1000,
    n_scan: int = 200,
    vectorized: bool = False,
) -> CalibrationSchedule:
    """Calibrate each time R(t) reaches r_min; the model's γ and reset mode apply.

    Parameters
    ----------
    model : CovarianceDegradation
    reliability : callable
        ``reliability(sigma_q (n, n)) -> float``, decreasing as Σq grows.
    r_min : float
    horizon : float
        Plan up to this many operating hours.
    max_events : int
    n_scan : int
        Samples per search for the next crossing.
    vectorized : bool
        ``reliability`` takes a stack (m, n, n) and returns (m,)
        (:func:`~kinrel.lifetime.reliability_curve`).

    Returns
    -------
    CalibrationSchedule

    Raises
    ------
    KinrelError
        If R is below r_min at t = 0, if a calibration does not bring R back above r_min
        (γ too close to 1), or if more than ``max_events`` calibrations are needed.
    """
    horizon = check_positive(horizon, "horizon")
    r_min = check_probability(r_min, "r_min")
    r0 = _r_of(model, reliability, 0.0, (), vectorized)
    if r0 < r_min:
        raise KinrelError(f"r_min: R(0) = {r0:.6g} is already below {r_min:g}")
    cals, r_after, start = [], [], 0.0
    while True:
        tc = first_crossing(model, reliability, r_min, t_max=horizon, t_start=start,
                            calibrations=cals, n_scan=n_scan, vectorized=vectorized)
        if tc is None:
            break
        if len(cals) >= max_events:
            raise KinrelError(f"max_events: more than {max_events} calibrations needed before {horizon:g} h")
        r_before = _r_of(model, reliability, tc, cals, vectorized)
        cals.append(tc)
        ra = _r_of(model, reliability, tc, cals, vectorized)
        if ra <= r_min or ra - r_before <= 1e-9 * max(abs(r_before), 1e-300):
            raise KinrelError(
                f"gamma: a calibration at {tc:.6g} h (reset {model.reset!r}, gamma {model.gamma:g}) does not bring "
                f"R back above r_min = {r_min:g} (R after = {ra:.6g})")
        r_after.append(ra)
        start = tc
    times = np.array(cals)
    return CalibrationSchedule(times, np.diff(np.concatenate([[0.0], times])), np.array(r_after),
                               r_min, model.gamma, horizon, model.reset)


@summary("method", field_item(lambda f: f.times.size, "times"),
         field_item(lambda f: (float(f.times[0]), float(f.times[-1])) if f.times.size else None, "span_h"),
         field_item(lambda f: float(np.min(f.reliability)) if f.reliability.size else None, "R_min", fmt="prob"), "confidence")
@dataclass(frozen=True)
class ReliabilityForecast:
    """R(t) with a forecast interval from the uncertainty of β.

    Attributes
    ----------
    times, reliability, lower, upper : ndarray, shape (m,)
    confidence : float
    method : str
    """

    times: np.ndarray
    reliability: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    confidence: float
    method: str

    def to_dataframe(self):
        """One row per time (needs pandas): ``time_h``, ``reliability``, ``lower``, ``upper`` (the band at ``confidence``)."""
        return dataframe({"time_h": self.times, "reliability": self.reliability, "lower": self.lower,
                          "upper": self.upper}, "ReliabilityForecast")


def _forecast_delta(model, reliability, t, cals, gain_se, zq, n_boot, rng, vec):
    r0 = reliability_curve(model, reliability, t, cals, vectorized=vec)
    h = max(1e-3 * gain_se, 1e-9 * max(model.gain, 1.0))
    lo_gain = max(model.gain - h, 0.0)
    rp = reliability_curve(model.with_gain(model.gain + h), reliability, t, cals, vectorized=vec)
    rm = reliability_curve(model.with_gain(lo_gain), reliability, t, cals, vectorized=vec)
    d = (rp - rm) / (model.gain + h - lo_gain)
    half = zq * np.abs(d) * gain_se
    return r0, np.clip(r0 - half, 0, 1), np.clip(r0 + half, 0, 1)


def _forecast_bootstrap(model, reliability, t, cals, gain_se, zq, n_boot, rng, vec):
    r0 = reliability_curve(model, reliability, t, cals, vectorized=vec)
    gains = np.maximum(model.gain + gain_se * rng.standard_normal(n_boot), 0.0)
    sims = np.array([reliability_curve(model.with_gain(g), reliability, t, cals, vectorized=vec) for g in gains])
    conf = 2 * ndtr(zq) - 1
    lo, hi = np.quantile(sims, [(1 - conf) / 2, (1 + conf) / 2], axis=0)
    return r0, lo, hi


_FORECASTS = {"delta": _forecast_delta, "bootstrap": _forecast_bootstrap}


def forecast_reliability(
    model: CovarianceDegradation,
    reliability: ReliabilityFn,
    times,
    *,
    gain_se: float,
    confidence: float = 0.95,
    method: Literal["delta", "bootstrap"] = "delta",
    calibrations: Sequence[float] = (),
    n_boot: int = 400,
    seed=None,
    vectorized: bool = False,
) -> ReliabilityForecast:
    """Forecast interval for R(t) from the standard error of the fitted gain β.

    ``"delta"``: ``R ± z |dR/dβ| se`` (central difference), clipped to [0, 1].
    ``"bootstrap"``: parametric — β ~ N(β̂, se²) truncated at 0, ``n_boot`` draws with
    ``seed``, percentile interval. Only β's uncertainty is propagated (k, η, Σq(0) are
    taken as known).

    Parameters
    ----------
    model : CovarianceDegradation
        With the fitted gain.
    reliability : callable
    times : array_like, shape (m,)
    gain_se : float
    confidence : float
    method : {"delta", "bootstrap"}
    calibrations : array_like
    n_boot : int
    seed : int or Generator, optional
    vectorized : bool
        ``reliability`` takes a stack (m, n, n) and returns (m,): one call per curve.

    Returns
    -------
    ReliabilityForecast
    """
    fun = check_choice(method, "method", _FORECASTS)
    confidence = check_probability(confidence, "confidence")
    gain_se = check_nonnegative(gain_se, "gain_se")
    n_boot = int(check_positive(n_boot, "n_boot"))
    t = as_float_array(times, "times", ndim_min=1).reshape(-1)
    zq = normal_quantile(confidence)
    rng = np.random.default_rng(seed)
    r0, lo, hi = fun(model, reliability, t, calibrations, gain_se, zq, n_boot, rng, vectorized)
    return ReliabilityForecast(t, r0, lo, hi, confidence, method)
