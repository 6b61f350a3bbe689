"""Operational reliability of a study: R(t) as the arm wears, and when to recalibrate.

Joins a study's targets and tolerance (the geometric reliability, analytic first-order
estimator) with the degradation model Σq(t) of :mod:`kinrel.lifetime`, configured by
the study's ``[degradation]`` section (see docs/lifetime.md):

```toml
[degradation]
preset = "paper"              # or give shape, scale_h, gain, gain_se, gamma explicitly
# accuracy_checks = "accuracy_checks_synthetic.csv"   # fit the gain from periodic checks
r_min = 0.90
horizon_h = 20000
```
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from kinrel._core.display import dataframe, field_item, summary
from kinrel._core.validation import KinrelError, check_choice, check_nonnegative, check_positive, check_probability
from kinrel.lifetime import (
    PAPER_DEGRADATION,
    CovarianceDegradation,
    first_crossing,
    fit_degradation,
    forecast_reliability,
    horizon_validation,
    read_accuracy_checks,
    recalibration_schedule,
)
from kinrel.reliability import Problem
from kinrel.reliability.analytic import probability_batch

__all__ = ["DegradationSpec", "TargetForecast", "StudyForecast", "degradation_spec", "forecast_study", "target_reliability",
           "covariance_reliability"]

_PRESETS = {"paper": PAPER_DEGRADATION}


@summary("shape", field_item("scale", "scale_h"), "gain", "gain_se", "gamma", "reset", field_item("r_min", "r_min", fmt="prob"),
         field_item("horizon", "horizon_h"))
@dataclass(frozen=True)
class DegradationSpec:
    """The degradation settings of a study (hours, dimensionless gain)."""

    shape: float
    scale: float
    gain: float
    gain_se: float
    gamma: float
    reset: str
    r_min: float
    horizon: float
    calibrations: tuple[float, ...]
    source: str
    fit: Any = None
    validation: Any = None


def _hours(table, key, default=None):
    for k in (f"{key}_h", key):
        if k in table:
            v = table[k]
            return [float(x) for x in v] if isinstance(v, list) else float(v)
    if default is None:
        raise KinrelError(f"degradation: missing {key}_h")
    return default


def degradation_spec(study) -> DegradationSpec:
    """Read the study's ``[degradation]`` section (fitting the gain from checks if given)."""
    raw = study.raw.get("degradation")
    if raw is None:
        raise KinrelError(f"study {study.name}: no [degradation] section (see docs/lifetime.md)")
    known = {"preset", "shape", "scale_h", "gain", "gain_se", "gamma", "reset", "r_min", "horizon_h",
             "calibrations_h", "accuracy_checks", "value_column", "time_column", "horizon_validation_h"}
    unknown = set(raw) - known
    if unknown:
        raise KinrelError(f"degradation: unknown field(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(known))}")
    base: dict = {}
    source = "study file"
    if "preset" in raw:
        p = check_choice(raw["preset"], "degradation.preset", _PRESETS)
        base = {"shape": p.shape, "scale": p.scale, "gain": p.gain, "gain_se": p.gain_se, "gamma": p.gamma}
        source = p.source
    shape = check_positive(raw.get("shape", base.get("shape", np.nan)), "degradation.shape")
    scale = check_positive(_hours(raw, "scale", base.get("scale")), "degradation.scale_h")
    gamma = check_probability(raw.get("gamma", base.get("gamma", 1.0)), "degradation.gamma", open_interval=False)
    fit = validation = None
    if "accuracy_checks" in raw:
        path = Path(raw["accuracy_checks"])
        if not path.is_absolute() and study.source != "<dict>":
            path = Path(study.source).parent / path
        checks = read_accuracy_checks(path, value_column=raw.get("value_column", "trace_mm2"),
                                      time_column=raw.get("time_column", "hours"))
        fit = fit_degradation(checks.hours, checks.values, model="weibull", shape=shape, scale=scale)
        gain, gain_se = float(fit.relative_gain), float(fit.relative_gain_se)
        source = f"gain fitted to {path.name} (R^2 = {fit.r2:.3f})"
        if "horizon_validation_h" in raw:
            validation = horizon_validation(checks.hours, checks.values, [tuple(x) for x in raw["horizon_validation_h"]],
                                            model="weibull", shape=shape, scale=scale)
    else:
        gain = check_nonnegative(raw.get("gain", base.get("gain", np.nan)), "degradation.gain")
        gain_se = check_nonnegative(raw.get("gain_se", base.get("gain_se", 0.0)), "degradation.gain_se")
    return DegradationSpec(
        shape=shape, scale=scale, gain=gain, gain_se=gain_se, gamma=gamma,
        reset=check_choice(raw.get("reset", "total"), "degradation.reset", ("total", "excess")),
        r_min=check_probability(raw.get("r_min", 0.9), "degradation.r_min"),
        horizon=check_positive(_hours(raw, "horizon", 20000.0), "degradation.horizon_h"),
        calibrations=tuple(_hours(raw, "calibrations", [])), source=source, fit=fit, validation=validation,
    )


@summary("target", field_item("r0", "R0", fmt="prob"), field_item("crossing", "below_r_min_at_h"),
         field_item(lambda f: f.schedule_times.size, "calibrations"), field_item(lambda f: f.times.size, "times"))
@dataclass(frozen=True, eq=False)
class TargetForecast:
    """R(t) of one target: curve with a forecast interval, threshold crossing, schedule."""

    target: str
    times: np.ndarray
    reliability: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    r0: float
    crossing: float | None
    schedule_times: np.ndarray
    schedule_intervals: np.ndarray

    def to_dataframe(self):
        """One row per time (needs pandas): ``target``, ``time_h``, ``reliability``, ``lower``, ``upper``."""
        return dataframe({"target": [self.target] * self.times.size, "time_h": self.times,
                          "reliability": self.reliability, "lower": self.lower, "upper": self.upper}, "TargetForecast")

    def to_dict(self) -> dict:
        return {
            "target": self.target,
            "r0": self.r0,
            "time_below_r_min_h": self.crossing,
            "recalibrate_at_h": self.schedule_times.tolist(),
            "recalibration_intervals_h": self.schedule_intervals.tolist(),
            "times_h": self.times.tolist(),
            "reliability": self.reliability.tolist(),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
        }


@summary(field_item(lambda s: tuple(t.target for t in s.targets), "targets"), field_item("spec.gain", "gain"),
         field_item("spec.r_min", "r_min", fmt="prob"), field_item("spec.horizon", "horizon_h"))
@dataclass(frozen=True, eq=False)
class StudyForecast:
    spec: DegradationSpec
    targets: tuple[TargetForecast, ...]

    def to_dataframe(self):
        """Every target's R(t), stacked (long format; needs pandas): ``target``, ``time_h``,
        ``reliability``, ``lower``, ``upper``."""
        cat = lambda name: np.concatenate([getattr(t, name) for t in self.targets]) if self.targets else []  # noqa: E731
        return dataframe({"target": [t.target for t in self.targets for _ in range(t.times.size)], "time_h": cat("times"),
                          "reliability": cat("reliability"), "lower": cat("lower"), "upper": cat("upper")}, "StudyForecast")

    def to_dict(self) -> dict:
        s = self.spec
        out = {
            "degradation": {"shape": s.shape, "scale_h": s.scale, "gain": s.gain, "gain_se": s.gain_se,
                            "gamma": s.gamma, "reset": s.reset, "r_min": s.r_min, "horizon_h": s.horizon,
                            "source": s.source},
            "targets": [t.to_dict() for t in self.targets],
        }
        if s.validation is not None:
            out["horizon_validation"] = s.validation.as_dicts()
        return out


def covariance_reliability(domain, jacobian: np.ndarray, mean: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """R of ``N(mean, J S J^T)`` in ``domain`` as a function of the parameter covariance S, vectorized.

    Parameters
    ----------
    domain : Domain
    jacobian : (6, k) float
        Pose-deviation sensitivity to the k parameters at one configuration
        (``PoseDistribution.jacobian``).
    mean : (6,) float
        Mean pose deviation (``PoseDistribution.mean``); it does not depend on S.

    Returns
    -------
    callable
        ``reliability(S (m, k, k)) -> (m,)`` (the ``vectorized=True`` form of
        :mod:`kinrel.lifetime`): one batched analytic evaluation
        (:func:`~kinrel.reliability.analytic.probability_batch`) per call, the
        ``analytic`` estimator's value at each S.
    """
    J = np.asarray(jacobian, dtype=float)
    mu = np.asarray(mean, dtype=float)

    def reliability(S: np.ndarray) -> np.ndarray:
        cov = np.einsum("ik,mkl,jl->mij", J, np.asarray(S, dtype=float), J)
        cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
        return probability_batch(domain, np.broadcast_to(mu, cov.shape[:-1]), cov).reliability

    return reliability


def target_reliability(study, q, name: str = "target") -> Callable[[np.ndarray], np.ndarray]:
    """:func:`covariance_reliability` of a study's tolerance at configuration ``q``.

    The pose Jacobian and mean deviation at ``q`` do not depend on the covariance, so they
    are computed once.
    """
    d = Problem(study.errors, q, study.tolerance, name).first_order
    return covariance_reliability(study.tolerance, d.jacobian, d.mean)


def forecast_study(study, *, target: str | None = None, n_times: int = 41, confidence: float = 0.95,
                   progress: Callable[[dict], Any] | None = None) -> StudyForecast:
    """R(t) forecast, first time below ``r_min`` and the recalibration schedule per target.

    R at each time is the analytic (first-order) reliability of Σq(t)
    (:func:`target_reliability`); ``progress`` (optional) receives
    ``{"fraction", "label"}`` as the targets are done.
    """
    spec = degradation_spec(study)
    errors = study.errors
    errors.require_gaussian("the forecast (analytic R at each time)")
    model = CovarianceDegradation(errors.covariance, spec.gain, spec.shape, spec.scale, gamma=spec.gamma, reset=spec.reset)
    times = np.linspace(0.0, spec.horizon, int(n_times))
    targets = [study.target(target)] if target else list(study.targets)
    out = []
    for i, t in enumerate(targets):
        if progress is not None:
            progress({"fraction": i / len(targets), "label": t.name})
        rel = target_reliability(study, t.q, t.name)
        fc = forecast_reliability(model, rel, times, gain_se=spec.gain_se, confidence=confidence,
                                  calibrations=spec.calibrations, vectorized=True)
        r0 = float(rel(errors.covariance[None])[0])
        crossing = None if r0 < spec.r_min else first_crossing(model, rel, spec.r_min, t_max=spec.horizon,
                                                                   calibrations=spec.calibrations, vectorized=True)
        if r0 >= spec.r_min and spec.gamma < 1:
            try:
                sch = recalibration_schedule(model, rel, spec.r_min, horizon=spec.horizon, vectorized=True)
                st, si = sch.times, sch.intervals
            except KinrelError:
                st, si = np.array([]), np.array([])
        else:
            st, si = np.array([]), np.array([])
        out.append(TargetForecast(t.name, times, fc.reliability, fc.lower, fc.upper, r0, crossing, st, si))
    if progress is not None:
        progress({"fraction": 1.0, "label": "done"})
    return StudyForecast(spec, tuple(out))
