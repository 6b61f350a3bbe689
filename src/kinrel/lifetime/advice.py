"""Which model a failure log supports, and why: lives, HPP, renewal Weibull or power-law NHPP.

Times between failures of a repairable system may be given a Weibull only when they are
independent and identically distributed, i.e. when trend tests find no trend;
:func:`recommend_model` runs the tests and says so in words and as fields.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from kinrel._core.display import field_item, summary
from kinrel._core.validation import KinrelError, check_probability
from kinrel.lifetime.logs import FailureLog
from kinrel.lifetime.nhpp import PowerLawFit, fit_power_law, laplace_test, mil_hdbk_189_test
from kinrel.lifetime.weibull import WeibullFit, fit_weibull

__all__ = ["ModelAdvice", "recommend_model"]


@summary("model", "reason", field_item(lambda a: len(a.trend_tests), "trend_tests"), field_item("power_law.beta", "beta"),
         field_item("weibull.shape", "weibull_shape"))
@dataclass(frozen=True)
class ModelAdvice:
    """Which model the log supports and why.

    Attributes
    ----------
    model : {"power-law NHPP", "HPP", "renewal Weibull", "Weibull lives", "exponential lives"}
    reason : str
        Plain words.
    trend_tests : tuple of TrendTest
        Empty for a lives log.
    power_law : PowerLawFit or None
    weibull : WeibullFit or None
        Fitted to lives, or to times between failures when no trend was found.
    alpha : float
    """

    model: str
    reason: str
    trend_tests: tuple = field(default_factory=tuple)
    power_law: PowerLawFit | None = None
    weibull: WeibullFit | None = None
    alpha: float = 0.05


def recommend_model(log: FailureLog, *, alpha: float = 0.05, confidence: float = 0.95) -> ModelAdvice:
    """Say which model fits a failure log, and why.

    * Lives log: Weibull; exponential when the shape interval contains 1.
    * Repairable log: Laplace and MIL-HDBK-189 trend tests. If either rejects a constant
      intensity at ``alpha``: power-law NHPP (times between failures are then not
      identically distributed, so a Weibull on them would be wrong). Otherwise the times
      between failures may be treated as a renewal process: a Weibull on them, or simply
      an HPP (exponential times, rate n/T) when its shape interval contains 1.

    Parameters
    ----------
    log : FailureLog
    alpha : float
        Significance level of the trend tests.
    confidence : float
        Level of the fitted intervals.

    Returns
    -------
    ModelAdvice
    """
    alpha = check_probability(alpha, "alpha")
    if not isinstance(log, FailureLog):
        raise KinrelError(f"log: expected a FailureLog, got {type(log).__name__}")
    if log.kind == "lives":
        w = fit_weibull(*log.life_data(), confidence=confidence)
        lo, hi = w.shape_ci_lr
        if lo <= 1 <= hi:
            return ModelAdvice("exponential lives",
                               f"component lives; the Weibull shape interval ({lo:.3g}, {hi:.3g}) contains 1, "
                               f"so a constant failure rate (exponential, MTTF {w.mean_life:.4g} h) is not rejected",
                               (), None, w, alpha)
        trend = "wear-out (increasing failure rate)" if w.shape > 1 else "infant mortality (decreasing rate)"
        return ModelAdvice("Weibull lives",
                           f"component lives; Weibull shape {w.shape:.3g} with interval ({lo:.3g}, {hi:.3g}) "
                           f"excludes 1: {trend}", (), None, w, alpha)
    t, end = log.failure_hours, log.end_hours
    tests = []
    for test in (laplace_test, mil_hdbk_189_test):
        try:
            tests.append(test(t, end))
        except KinrelError:
            pass
    if not tests:
        raise KinrelError(f"failure log {log.source}: expected at least 2 failures for trend tests, "
                          f"got {log.n_failures}")
    pl = None
    try:
        pl = fit_power_law(t, end, confidence=confidence)
    except KinrelError:
        pass
    significant = [tt for tt in tests if tt.p_value < alpha]
    if significant and pl is not None:
        direction = ("deteriorating: failures are becoming more frequent" if pl.beta > 1
                     else "improving: failures are becoming less frequent")
        pvals = ", ".join(f"{tt.name} p = {tt.p_value:.3g}" for tt in tests)
        return ModelAdvice(
            "power-law NHPP",
            f"one repairable system with a significant trend at {alpha:g} ({pvals}); beta = {pl.beta:.3g} "
            f"({direction}); times between failures are not identically distributed, so model the log as a "
            "power-law NHPP (Crow-AMSAA), not a Weibull life distribution",
            tuple(tests), pl, None, alpha)
    pvals = ", ".join(f"{tt.name} p = {tt.p_value:.3g}" for tt in tests)
    w = None
    try:
        w = fit_weibull(*log.life_data(), confidence=confidence)
    except KinrelError:
        pass
    rate = log.n_failures / end
    if w is None or w.shape_ci_lr[0] <= 1 <= w.shape_ci_lr[1]:
        extra = "" if w is None else f" and the Weibull shape of the times between failures ({w.shape:.3g}) is compatible with 1"
        return ModelAdvice(
            "HPP",
            f"one repairable system with no significant trend at {alpha:g} ({pvals}){extra}: a homogeneous "
            f"Poisson process with rate {rate:.4g} per hour (MTBF {1 / rate:.4g} h) describes the log",
            tuple(tests), pl, w, alpha)
    return ModelAdvice(
        "renewal Weibull",
        f"one repairable system with no significant trend at {alpha:g} ({pvals}): times between failures "
        f"may be treated as independent and identically distributed; their Weibull shape is {w.shape:.3g} "
        f"(interval {w.shape_ci_lr[0]:.3g} to {w.shape_ci_lr[1]:.3g}), MTBF {w.mean_life:.4g} h",
        tuple(tests), pl, w, alpha)
