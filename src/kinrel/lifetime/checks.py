"""Fitting degradation curves to periodic accuracy checks, and checking the fits.

Because ``tr(J Σq J^T)`` is linear in Σq, any trace-type accuracy measure follows
``y(t) = a + b Φ(t)`` with ``a = tr(J Σq(0) J^T)`` and ``b = β tr(J D J^T)``; with
proportional growth ``β = b / a`` (the model Σq(t) = Σq(0) + β D Φ(t) of
:mod:`kinrel.lifetime.degradation`). :func:`fit_degradation` estimates a and b by least
squares from periodic accuracy checks (use variances or traces, not RMS errors, which
are square roots and not linear in Σq), or fits a linear trend or a Wiener path;
:func:`compare_degradation_models` ranks the shapes by AIC and
:func:`horizon_validation` predicts later checks from early ones (the paper's Table 13).
Fits assume no calibration inside the series.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from scipy import optimize
from scipy.special import stdtrit

from kinrel._core.display import dataframe, estimate, field_item, parameter_frame, summary
from kinrel._core.validation import (
    KinrelError,
    as_float_array,
    check_choice,
    check_nonnegative,
    check_positive,
    check_probability,
)
from kinrel.lifetime.degradation import CovarianceDegradation, ResetMode, weibull_phi
from kinrel.lifetime.logs import csv_cells, describe_header, read_csv_rows

__all__ = [
    "RegressionFit",
    "WienerFit",
    "fit_degradation",
    "DegradationModelComparison",
    "compare_degradation_models",
    "AccuracyChecks",
    "read_accuracy_checks",
    "simulate_accuracy_checks",
    "HorizonRow",
    "HorizonValidation",
    "horizon_validation",
]

DegradationShape = Literal["weibull", "linear", "wiener"]


def _series(times, values):
    t = as_float_array(times, "times", ndim_min=1).reshape(-1)
    y = as_float_array(values, "values", ndim_min=1).reshape(-1)
    if t.size != y.size:
        raise KinrelError(f"values: expected {t.size} values (one per time), got {y.size}")
    if np.any(t < 0):
        raise KinrelError(f"times: expected operating hours >= 0, got {t.min():g}")
    order = np.argsort(t, kind="stable")
    return t[order], y[order]


@summary("model", estimate("slope", "slope", ci="slope_ci", level="confidence", fmt="g"), "intercept",
         estimate("relative_gain", "relative_gain", half_width="relative_gain_se", fmt="g"), "r2", "aicc", "n_obs")
@dataclass(frozen=True)
class RegressionFit:
    """Least-squares fit ``y = intercept + slope * f(t)`` with iid Gaussian errors.

    ``f = Φ`` (model ``"weibull"``, k and η given) or ``f = t`` (``"linear"``).

    Attributes
    ----------
    model : {"weibull", "linear"}
    intercept, slope : float
    cov : ndarray, shape (2, 2)
        Covariance of (intercept, slope).
    slope_se : float
    slope_ci : tuple of float
        Student-t interval at ``confidence``.
    relative_gain, relative_gain_se : float
        ``slope / intercept`` (β of proportional growth when f = Φ) and its delta-method
        standard error.
    r2 : float
    residual_sd : float
        sqrt(RSS / (n - 2)).
    loglik, aic, aicc : float
        Gaussian log-likelihood at the MLE of the error variance; 3 parameters.
    n_obs : int
    shape, scale : float or None
        Φ's parameters (model "weibull").
    confidence : float
    """

    model: str
    intercept: float
    slope: float
    cov: np.ndarray
    slope_se: float
    slope_ci: tuple[float, float]
    relative_gain: float
    relative_gain_se: float
    r2: float
    residual_sd: float
    loglik: float
    aic: float
    aicc: float
    n_obs: int
    shape: float | None = None
    scale: float | None = None
    confidence: float = 0.95
    n_params: int = 3

    def __post_init__(self):
        check_choice(self.model, "model", ("weibull", "linear"))
        object.__setattr__(self, "cov", as_float_array(self.cov, "cov", tail=(2, 2)))

    def to_dataframe(self):
        """The fitted parameters as a ``pandas.DataFrame`` (needs pandas): rows ``intercept``,
        ``slope`` (with ``slope_ci``), ``relative_gain``; columns ``parameter``, ``unit`` (empty:
        the unit of the checked value, per regressor unit), ``estimate``, ``std_error``, ``ci_low``, ``ci_high``."""
        return parameter_frame("RegressionFit", ("intercept", "slope", "relative_gain"),
                               (self.intercept, self.slope, self.relative_gain),
                               std_error=(float(np.sqrt(self.cov[0, 0])), self.slope_se, self.relative_gain_se),
                               ci_low=(None, self.slope_ci[0], None), ci_high=(None, self.slope_ci[1], None))

    def regressor(self, t) -> np.ndarray:
        t = as_float_array(t, "t")
        return weibull_phi(t, self.shape, self.scale) if self.model == "weibull" else t

    def predict(self, t) -> np.ndarray:
        """Fitted mean at t; same shape as t."""
        return self.intercept + self.slope * self.regressor(t)

    def predict_se(self, t) -> np.ndarray:
        """Standard error of the fitted mean at t; same shape as t."""
        f = self.regressor(t)
        c = self.cov
        return np.sqrt(c[0, 0] + 2 * f * c[0, 1] + f * f * c[1, 1])

    def to_model(self, sigma0, *, direction=None, gamma: float = 1.0,
                 reset: ResetMode = "total") -> CovarianceDegradation:
        """The Σq(t) model with β = relative_gain (proportional growth) or, with a direction,
        β = slope as given (then the slope must be in the direction's units)."""
        if self.model != "weibull":
            raise KinrelError(f"model: expected a 'weibull' fit to build Σq(t), got {self.model!r}")
        gain = self.relative_gain if direction is None else self.slope
        return CovarianceDegradation(sigma0, gain, self.shape, self.scale, direction, gamma, reset)


@summary("model", "y0", "drift", "diffusion", "noise", "aicc", "n_obs")
@dataclass(frozen=True)
class WienerFit:
    """Wiener-process degradation path observed with measurement noise.

    ``y(t) = y0 + drift * t + sqrt(diffusion) * W(t) + e``, ``e ~ N(0, noise)``; path mean
    ``y0 + drift t`` and variance ``diffusion * t`` (plus ``noise`` for a measurement).
    Four parameters, by maximum likelihood (the variance ratio by a bounded 1-D search,
    everything else in closed form).

    Attributes
    ----------
    y0, drift, diffusion, noise : float
    loglik, aic, aicc : float
    n_obs : int
    times, values : ndarray, shape (n_obs,)
        The data (for conditional prediction).
    """

    y0: float
    drift: float
    diffusion: float
    noise: float
    loglik: float
    aic: float
    aicc: float
    n_obs: int
    times: np.ndarray
    values: np.ndarray
    model: str = "wiener"
    n_params: int = 4

    def to_dataframe(self):
        """The four parameters (``y0``, ``drift``, ``diffusion``, ``noise``) as a ``pandas.DataFrame``
        (needs pandas), estimates only (the fit gives no intervals; those columns are NaN)."""
        return parameter_frame("WienerFit", ("y0", "drift", "diffusion", "noise"),
                               (self.y0, self.drift, self.diffusion, self.noise))

    def mean(self, t) -> np.ndarray:
        """Path mean y0 + drift t; same shape as t."""
        return self.y0 + self.drift * as_float_array(t, "t")

    def variance(self, t) -> np.ndarray:
        """Unconditional variance of a measurement at t: diffusion t + noise."""
        return self.diffusion * np.maximum(as_float_array(t, "t"), 0.0) + self.noise

    def predict(self, t) -> np.ndarray:
        """Mean of the path at t given the observed checks (kriging); same shape as t."""
        t = as_float_array(t, "t")
        tt = self.times
        v = self.diffusion * np.minimum.outer(tt, tt) + self.noise * np.eye(tt.size)
        resid = self.values - self.mean(tt)
        w = np.linalg.solve(v, resid)
        cross = self.diffusion * np.minimum(t[..., None], tt)
        return self.mean(t) + cross @ w


def _aic(ll, p, n):
    aic = 2 * p - 2 * ll
    aicc = aic + (2 * p * (p + 1) / (n - p - 1) if n - p - 1 > 0 else math.inf)
    return aic, aicc


def _fit_regression(t, y, f, model, confidence, shape=None, scale=None):
    n = t.size
    if n < 3:
        raise KinrelError(f"values: expected at least 3 checks for a 2-parameter regression, got {n}")
    if np.ptp(f) <= 0:
        raise KinrelError("times: expected checks at different times (the regressor does not vary)")
    x = np.column_stack([np.ones(n), f])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ coef
    rss = float(resid @ resid)
    tss = float(((y - y.mean()) ** 2).sum())
    s2 = rss / (n - 2)
    cov = s2 * np.linalg.inv(x.T @ x)
    a, b = coef
    tq = stdtrit(n - 2, 0.5 + confidence / 2)  # the Student t quantile (scipy.special: no scipy.stats import)
    se_b = math.sqrt(cov[1, 1])
    if a == 0:
        raise KinrelError("values: fitted intercept is 0; the relative gain slope/intercept is undefined")
    grad = np.array([-b / a**2, 1 / a])
    rel_se = math.sqrt(max(grad @ cov @ grad, 0.0))
    sig2 = max(rss / n, np.finfo(float).tiny)
    ll = -0.5 * n * (math.log(2 * math.pi * sig2) + 1)
    aic, aicc = _aic(ll, 3, n)
    return RegressionFit(model, float(a), float(b), cov, se_b, (float(b - tq * se_b), float(b + tq * se_b)),
                         float(b / a), rel_se, float(1 - rss / tss) if tss > 0 else 1.0,
                         math.sqrt(s2), float(ll), float(aic), float(aicc), n, shape, scale, confidence)


def _fit_weibull_curve(t, y, *, shape, scale, confidence):
    if shape is None or scale is None:
        raise KinrelError("shape, scale: the 'weibull' degradation curve needs Φ's shape and scale "
                          "(e.g. from a preset such as PAPER_DEGRADATION); got none")
    return _fit_regression(t, y, weibull_phi(t, shape, scale), "weibull", confidence,
                           check_positive(shape, "shape"), check_positive(scale, "scale"))


def _fit_linear(t, y, *, shape, scale, confidence):
    return _fit_regression(t, y, t, "linear", confidence)


def _fit_wiener(t, y, *, shape, scale, confidence):
    n = t.size
    if n < 5:
        raise KinrelError(f"values: expected at least 5 checks for the 4-parameter Wiener model, got {n}")
    tmax = t.max()
    if tmax <= 0:
        raise KinrelError("times: expected checks at different times")
    s = t / tmax
    m = np.minimum.outer(s, s)
    x = np.column_stack([np.ones(n), s])
    eye = np.eye(n)

    def profile(log_rho):
        a = np.exp(log_rho) * m + eye
        ch = np.linalg.cholesky(a)
        xi = np.linalg.solve(ch, x)
        yi = np.linalg.solve(ch, y)
        coef, *_ = np.linalg.lstsq(xi, yi, rcond=None)
        r = yi - xi @ coef
        tau2 = max(float(r @ r) / n, np.finfo(float).tiny)
        logdet = 2 * np.log(np.diag(ch)).sum()
        ll = -0.5 * n * (math.log(2 * math.pi * tau2) + 1) - 0.5 * logdet
        return ll, coef, tau2

    grid = np.linspace(-12.0, 12.0, 97)
    lls = np.array([profile(g)[0] for g in grid])
    i = int(np.argmax(lls))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if hi > lo:
        res = optimize.minimize_scalar(lambda g: -profile(g)[0], bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-8})
        best = res.x if -res.fun >= lls[i] else grid[i]
    else:
        best = grid[i]
    ll, coef, tau2 = profile(best)
    rho = math.exp(best)
    aic, aicc = _aic(ll, 4, n)
    return WienerFit(float(coef[0]), float(coef[1] / tmax), float(rho * tau2 / tmax), float(tau2),
                     float(ll), float(aic), float(aicc), n, t, y)


_FITTERS = {"weibull": _fit_weibull_curve, "linear": _fit_linear, "wiener": _fit_wiener}


def fit_degradation(
    times,
    values,
    *,
    model: DegradationShape = "weibull",
    shape: float | None = None,
    scale: float | None = None,
    confidence: float = 0.95,
) -> RegressionFit | WienerFit:
    """Fit a degradation curve to a scalar accuracy measure from periodic checks.

    Parameters
    ----------
    times : array_like, shape (n,)
        Operating hours of the checks.
    values : array_like, shape (n,)
        The measure (e.g. tr(Σ_X) in any unit).
    model : {"weibull", "linear", "wiener"}
        ``"weibull"``: ``y = a + b Φ(t)`` (Φ's shape and scale given); ``"linear"``:
        ``y = a + b t``; ``"wiener"``: Wiener path with drift and measurement noise.
    shape, scale : float, optional
        Φ's parameters (required for ``"weibull"``).
    confidence : float

    Returns
    -------
    RegressionFit or WienerFit
    """
    fitter = check_choice(model, "model", _FITTERS)
    confidence = check_probability(confidence, "confidence")
    t, y = _series(times, values)
    return fitter(t, y, shape=shape, scale=scale, confidence=confidence)


@summary("best", "names", field_item("delta_aic", "delta_aic"))
@dataclass(frozen=True)
class DegradationModelComparison:
    """Degradation models ranked by AIC (smallest first).

    Attributes
    ----------
    fits : tuple
        The fits, best first.
    names : tuple of str
    aic, delta_aic, weights : ndarray, shape (m,)
        AIC, its difference to the best, Akaike weights ``exp(-Δ/2)/Σ``.
    aicc : ndarray, shape (m,)
        Small-sample AIC (reported; the ranking uses AIC).
    best : str
    summary : str
    """

    fits: tuple
    names: tuple
    aic: np.ndarray
    delta_aic: np.ndarray
    weights: np.ndarray
    aicc: np.ndarray
    best: str
    summary: str

    def to_dataframe(self):
        """One row per model, best first (needs pandas): ``model``, ``aic``, ``aicc``, ``delta_aic``, ``weight``."""
        return dataframe({"model": list(self.names), "aic": self.aic, "aicc": self.aicc, "delta_aic": self.delta_aic,
                          "weight": self.weights}, "DegradationModelComparison")


def compare_degradation_models(
    times,
    values,
    *,
    models: Sequence[DegradationShape] = ("weibull", "linear", "wiener"),
    shape: float | None = None,
    scale: float | None = None,
) -> DegradationModelComparison:
    """Fit several degradation shapes to the same checks and rank them by AIC.

    All likelihoods are of the same data vector, so the AIC values are comparable.
    Differences below about 2 mean the data do not distinguish the models.

    Parameters
    ----------
    times, values : array_like, shape (n,)
    models : sequence of {"weibull", "linear", "wiener"}
    shape, scale : float, optional
        Φ's parameters (needed when "weibull" is compared).

    Returns
    -------
    DegradationModelComparison
    """
    if not models:
        raise KinrelError("models: expected at least one model name, got none")
    fits = [fit_degradation(times, values, model=m, shape=shape, scale=scale) for m in models]
    aic = np.array([f.aic for f in fits])
    order = np.argsort(aic, kind="stable")
    fits = tuple(fits[i] for i in order)
    names = tuple(models[i] for i in order)
    aic = aic[order]
    delta = aic - aic[0]
    w = np.exp(-delta / 2)
    w /= w.sum()
    aicc = np.array([f.aicc for f in fits])
    if len(fits) == 1:
        text = f"only {names[0]} was fitted"
    elif delta[1] < 2:
        text = (f"{names[0]} and {names[1]} fit about equally well (ΔAIC = {delta[1]:.2f} < 2); "
                "the data do not tell them apart")
    else:
        text = f"the data prefer {names[0]} (ΔAIC to {names[1]} = {delta[1]:.2f}, weight {w[0]:.2f})"
    return DegradationModelComparison(fits, names, aic, delta, w, aicc, names[0], text)


def simulate_accuracy_checks(times, *, baseline: float, gain: float, shape: float, scale: float,
                             noise_sd: float, seed=None) -> np.ndarray:
    """Synthetic checks ``baseline * (1 + gain Φ(t)) + N(0, noise_sd²)`` (proportional growth).

    Returns
    -------
    ndarray, same shape as times
    """
    t = as_float_array(times, "times")
    baseline = check_positive(baseline, "baseline")
    gain = check_nonnegative(gain, "gain")
    noise_sd = check_nonnegative(noise_sd, "noise_sd")
    rng = np.random.default_rng(seed)
    return baseline * (1 + gain * weibull_phi(t, shape, scale)) + noise_sd * rng.standard_normal(t.shape)


@summary(field_item(lambda c: c.hours.size, "checks"), field_item(lambda c: float(c.hours[-1]) if c.hours.size else None, "last_h"),
         "value_name", "source")
@dataclass(frozen=True)
class AccuracyChecks:
    """Periodic accuracy checks: times (hours, shape (n,)) and one scalar measure (n,)."""

    hours: np.ndarray
    values: np.ndarray
    value_name: str
    source: str = "<array>"

    def to_dataframe(self):
        """One row per check (needs pandas): ``time_h`` and the measure, named ``value_name``."""
        return dataframe({"time_h": self.hours, self.value_name: self.values}, "AccuracyChecks")

    def __post_init__(self):
        t, y = _series(self.hours, self.values)
        if t.size == 0:
            raise KinrelError("hours: expected at least one check, got none")
        object.__setattr__(self, "hours", t)
        object.__setattr__(self, "values", y)


def read_accuracy_checks(path, *, value_column: str = "trace_mm2", time_column: str = "hours") -> AccuracyChecks:
    """Read accuracy checks from a CSV with a header (``#`` lines are comments).

    Parameters
    ----------
    path : path-like
    value_column : str
        Column with the scalar measure (kept in the file's unit).
    time_column : str
        Column with operating hours.

    Returns
    -------
    AccuracyChecks
    """
    name = os.fspath(path)
    where = f"accuracy checks {name}"
    header_line, header, rows = read_csv_rows(name, where, "checks")
    idx = []
    for col in (time_column, value_column):
        if col.lower() not in header:
            raise KinrelError(f"{where}: line {header_line}: expected a column {col!r}, {describe_header(header)}")
        idx.append(header.index(col.lower()))
    t, y, bad = [], [], []
    for lineno, text in rows:
        cells = csv_cells(text, lineno, where)
        try:
            t.append(float(cells[idx[0]]))
            y.append(float(cells[idx[1]]))
        except (ValueError, IndexError):
            bad.append(f"line {lineno}")
            if len(t) > len(y):
                t.pop()
    if bad:
        raise KinrelError(f"{where}: expected numbers in {time_column!r} and {value_column!r}, "
                          f"malformed: {', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}")
    return AccuracyChecks(np.array(t), np.array(y), value_column, name)

# ---------------------------------------------------------------------------------------
# Horizon validation (the paper's Table 13)
# ---------------------------------------------------------------------------------------

@summary("horizon", "train_end", "n_train", "predicted", "observed", "relative_error")
@dataclass(frozen=True)
class HorizonRow:
    """One row: fit on checks with t <= train_end, predict the check at ``horizon``.

    ``relative_error = (predicted - observed) / observed``.
    """

    horizon: float
    train_end: float
    n_train: int
    predicted: float
    observed: float
    relative_error: float


@summary("model", field_item(lambda v: len(v.rows), "rows"),
         field_item(lambda v: max((abs(r.relative_error) for r in v.rows), default=None), "max_abs_relative_error"))
@dataclass(frozen=True)
class HorizonValidation:
    """Rows of predicted vs observed values (see :func:`horizon_validation`)."""

    rows: tuple
    model: str

    def to_dataframe(self):
        """One row per horizon (needs pandas): ``horizon_h``, ``train_end_h``, ``n_train``, ``predicted``,
        ``observed``, ``relative_error``."""
        rows = self.rows
        return dataframe({"horizon_h": [r.horizon for r in rows], "train_end_h": [r.train_end for r in rows],
                          "n_train": [r.n_train for r in rows], "predicted": [r.predicted for r in rows],
                          "observed": [r.observed for r in rows], "relative_error": [r.relative_error for r in rows]},
                         "HorizonValidation")

    def as_dicts(self) -> list[dict]:
        return [dict(vars(r)) for r in self.rows]


def horizon_validation(
    times,
    values,
    splits: Sequence[tuple[float, float]],
    *,
    model: DegradationShape = "weibull",
    shape: float | None = None,
    scale: float | None = None,
    tolerance: float | None = None,
) -> HorizonValidation:
    """Fit on early checks and predict a later one, for each (train_end, horizon) pair.

    Parameters
    ----------
    times, values : array_like, shape (n,)
        Checks (hours, measure).
    splits : sequence of (float, float)
        ``(train_end, horizon)`` in hours, e.g. months 1-12 -> month 15 as (3600, 4500)
        with 300 h per month.
    model, shape, scale
        As :func:`fit_degradation`.
    tolerance : float, optional
        How far (hours) the nearest check may be from ``horizon``; default half the
        median spacing of the checks.

    Returns
    -------
    HorizonValidation
    """
    t, y = _series(times, values)
    tol = 0.5 * float(np.median(np.diff(t))) if tolerance is None else check_nonnegative(tolerance, "tolerance")
    rows = []
    for train_end, horizon in splits:
        train_end = check_nonnegative(train_end, "train_end")
        horizon = check_nonnegative(horizon, "horizon")
        if horizon <= train_end:
            raise KinrelError(f"horizon: expected a time after train_end ({train_end:g} h), got {horizon:g}")
        keep = t <= train_end
        j = int(np.argmin(np.abs(t - horizon)))
        if abs(t[j] - horizon) > tol:
            raise KinrelError(f"horizon: expected a check within {tol:g} h of {horizon:g} h, nearest is {t[j]:g} h")
        fit = fit_degradation(t[keep], y[keep], model=model, shape=shape, scale=scale)
        pred = float(fit.predict(t[j]))
        rows.append(HorizonRow(float(t[j]), train_end, int(keep.sum()), pred, float(y[j]),
                               float((pred - y[j]) / y[j])))
    return HorizonValidation(tuple(rows), model)
