"""Accuracy degradation over operating time: Σq(t), calibration resets, planning.

The model (the paper's §9.4, written out so that every symbol has one meaning)::

    Σq(t) = Σq(0) + β · D · Φ(t),      Φ(t) = 1 - exp(-(t/η)**k)

* ``Σq(0)`` — the (n, n) joint/geometric error covariance after commissioning.
* ``D`` — the (n, n) symmetric positive semi-definite *direction* of growth. Default
  ``D = Σq(0)``: proportional growth, every variance grows by the same factor
  ``1 + β Φ(t)`` and correlations stay as they were; β is then dimensionless (the
  relative growth reached when Φ = 1). With any other ``D``, β carries D's units.
* ``Φ`` — a Weibull CDF in operating hours (shape k, scale η) used as a *shape of
  the degradation curve*, not as a life distribution. The paper's values (k = 1.18,
  η = 9200 h, β = 0.23 ± 0.04, γ = 0.85) are available only as the named preset
  :data:`PAPER_DEGRADATION`; nothing defaults to them.

Calibration at time ``c`` is a reset; the wear clock (operating hours) keeps running::

    reset="total"  (the paper):  Σq(c+) = γ Σq(c-)
    reset="excess":              Σq(c+) = Σq(0) + γ (Σq(c-) - Σq(0))
    afterwards                   Σq(t)  = Σq(c+) + β D (Φ(t) - Φ(c))

"total" can take Σq below Σq(0) when applied early; "excess" reduces only the growth
and never goes below the baseline. With γ < 1 a calibration does not restore Σq(0)
fully (the paper's γ = 0.85 removes 15 %), so the interval after the first calibration
is shorter than the first one; :func:`recalibration_schedule` computes the whole
schedule for a given reliability threshold (:mod:`kinrel.lifetime.planning`).

This module holds the model and R(t) of a model: :func:`reliability_curve` and
:func:`first_crossing`. Fits to accuracy checks are in :mod:`kinrel.lifetime.checks`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Literal, Sequence

import numpy as np
from scipy import optimize

from kinrel._core.display import field_item, summary
from kinrel._core.validation import (
    KinrelError,
    as_float_array,
    check_choice,
    check_nonnegative,
    check_positive,
    check_probability,
)

__all__ = [
    "DegradationPreset",
    "PAPER_DEGRADATION",
    "weibull_phi",
    "CovarianceDegradation",
    "reliability_curve",
    "first_crossing",
]

ResetMode = Literal["total", "excess"]


@summary()
@dataclass(frozen=True)
class DegradationPreset:
    """Named parameter values for the degradation model.

    Attributes
    ----------
    shape, scale : float
        Weibull shape k and scale η (hours) of Φ.
    gain, gain_se : float
        β (relative, proportional growth) and its standard error.
    gamma : float
        Calibration reset factor.
    source : str
    """

    shape: float
    scale: float
    gain: float
    gain_se: float
    gamma: float
    source: str

    def __post_init__(self):
        check_positive(self.shape, "shape")
        check_positive(self.scale, "scale")
        check_nonnegative(self.gain, "gain")
        check_nonnegative(self.gain_se, "gain_se")
        g = check_positive(self.gamma, "gamma")
        if g > 1:
            raise KinrelError(f"gamma: expected a number in (0, 1], got {g:g}")


#: The values printed in the paper (Issametova et al. 2026, §9.4 and the discussion of
#: Table 13): k = 1.18, η = 9200 h, β = 0.23 ± 0.04, γ ≈ 0.85. The paper's own failure log
#: (27 failures in 5400 h of one cell) cannot have produced a Weibull scale of 9200 h as
#: a life distribution (see docs/lifetime.md); use these only to reproduce the paper.
PAPER_DEGRADATION = DegradationPreset(
    shape=1.18, scale=9200.0, gain=0.23, gain_se=0.04, gamma=0.85,
    source="Issametova et al., Mathematics 2026, 14(3), 580, section 9.4 (as printed)",
)


def weibull_phi(t, shape: float, scale: float) -> np.ndarray:
    """Φ(t) = 1 - exp(-(t/η)**k) for t >= 0 (0 for t < 0); same shape as t."""
    k = check_positive(shape, "shape")
    eta = check_positive(scale, "scale")
    t = np.maximum(as_float_array(t, "t"), 0.0)
    return -np.expm1(-((t / eta) ** k))


def _check_covariance(m, name, *, definite):
    a = as_float_array(m, name, tail=(None, None))
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise KinrelError(f"{name}: expected a square (n, n) matrix, got shape {a.shape}")
    scale = max(np.abs(a).max(), np.finfo(float).tiny)
    if not np.allclose(a, a.T, rtol=0, atol=1e-12 * scale):
        raise KinrelError(f"{name}: expected a symmetric matrix, got max |A - A^T| = {np.abs(a - a.T).max():.3g}")
    a = 0.5 * (a + a.T)
    lo = np.linalg.eigvalsh(a).min()
    if definite and lo <= 0:
        raise KinrelError(f"{name}: expected a positive definite matrix, got smallest eigenvalue {lo:.3g}")
    if not definite and lo < -1e-12 * scale:
        raise KinrelError(f"{name}: expected a positive semi-definite matrix, got smallest eigenvalue {lo:.3g}")
    return a


def _reset_total(s, s0, gamma):
    return gamma * s


def _reset_excess(s, s0, gamma):
    return s0 + gamma * (s - s0)


_RESETS = {"total": _reset_total, "excess": _reset_excess}


def _calibration_times(calibrations):
    c = as_float_array(calibrations, "calibrations").reshape(-1)
    if np.any(c < 0):
        raise KinrelError(f"calibrations: expected times >= 0, got {c.min():g}")
    return np.sort(c)


@summary(field_item("sigma0", "sigma0"), "gain", "shape", field_item("scale", "scale_h"), "gamma", "reset")
@dataclass(frozen=True)
class CovarianceDegradation:
    """Σq(t) = Σq(0) + β D Φ(t) with calibration resets (see the module docstring).

    Parameters
    ----------
    sigma0 : ndarray, shape (n, n)
        Baseline covariance Σq(0), symmetric positive definite.
    gain : float
        β >= 0.
    shape, scale : float
        Weibull shape k and scale η (hours) of Φ.
    direction : ndarray, shape (n, n), optional
        D, symmetric positive semi-definite; default Σq(0) (proportional growth).
    gamma : float
        Calibration reset factor in (0, 1].
    reset : {"total", "excess"}
        How a calibration acts.
    """

    sigma0: np.ndarray
    gain: float
    shape: float
    scale: float
    direction: np.ndarray | None = None
    gamma: float = 1.0
    reset: ResetMode = "total"

    def __post_init__(self):
        s0 = _check_covariance(self.sigma0, "sigma0", definite=True)
        d = s0 if self.direction is None else _check_covariance(self.direction, "direction", definite=False)
        if d.shape != s0.shape:
            raise KinrelError(f"direction: expected shape {s0.shape} like sigma0, got {d.shape}")
        object.__setattr__(self, "sigma0", s0)
        object.__setattr__(self, "direction", d)
        object.__setattr__(self, "gain", check_nonnegative(self.gain, "gain"))
        object.__setattr__(self, "shape", check_positive(self.shape, "shape"))
        object.__setattr__(self, "scale", check_positive(self.scale, "scale"))
        g = check_positive(self.gamma, "gamma")
        if g > 1:
            raise KinrelError(f"gamma: expected a number in (0, 1], got {g:g}")
        object.__setattr__(self, "gamma", g)
        check_choice(self.reset, "reset", _RESETS)

    @classmethod
    def from_preset(cls, sigma0, preset: DegradationPreset, *, direction=None,
                    reset: ResetMode = "total") -> "CovarianceDegradation":
        """A model with the preset's k, η, β and γ (e.g. :data:`PAPER_DEGRADATION`)."""
        return cls(sigma0, preset.gain, preset.shape, preset.scale, direction, preset.gamma, reset)

    def with_gain(self, gain: float) -> "CovarianceDegradation":
        return replace(self, gain=gain)

    def phi(self, t) -> np.ndarray:
        """Φ(t); same shape as t."""
        return weibull_phi(t, self.shape, self.scale)

    def sigma(self, t, calibrations: Sequence[float] = ()) -> np.ndarray:
        """Σq(t) with resets at the given calibration times (right-continuous).

        Parameters
        ----------
        t : float or array_like, shape (...)
            Operating hours (>= 0).
        calibrations : array_like, shape (m,)
            Calibration times (hours).

        Returns
        -------
        ndarray, shape (..., n, n)
        """
        t = as_float_array(t, "t")
        if np.any(t < 0):
            raise KinrelError(f"t: expected operating hours >= 0, got {t.min():g}")
        c = _calibration_times(calibrations)
        reset = _RESETS[self.reset]
        bd = self.gain * self.direction
        starts = [self.sigma0]
        prev, state = 0.0, self.sigma0
        phi_c = self.phi(c) if c.size else c
        for j in range(c.size):
            before = state + bd * (phi_c[j] - (self.phi(prev) if j else 0.0))
            state = reset(before, self.sigma0, self.gamma)
            starts.append(state)
            prev = c[j]
        starts = np.stack(starts)
        origin = np.concatenate([[0.0], c])
        j = np.searchsorted(c, t, side="right")
        grow = self.phi(t) - self.phi(origin[j])
        return starts[j] + grow[..., None, None] * bd


# ---------------------------------------------------------------------------------------
# R(t) of the model
# ---------------------------------------------------------------------------------------

ReliabilityFn = Callable[[np.ndarray], float]
"""``reliability(sigma_q (n, n)) -> float``; with ``vectorized=True`` in the functions below,
``reliability(sigma_q (m, n, n)) -> (m,)``: R at a stack of covariances in one call (one
batched kernel call instead of m, e.g.
:func:`kinrel.reliability.analytic.probability_batch`)."""

#: Times evaluated per call of a vectorized reliability while scanning for a crossing (a call
#: costs little more for 256 covariances than for one, so the scan of 200 points is one call).
_SCAN_CHUNK = 256


def _r_many(model, reliability, t, calibrations, vectorized: bool = False) -> np.ndarray:
    """R at the times ``t`` (m,): one call of a vectorized ``reliability``, else one call per time."""
    t = np.asarray(t, dtype=float).reshape(-1)
    if vectorized:
        vals = np.asarray(reliability(model.sigma(t, calibrations)), dtype=float)
        if vals.shape != t.shape:
            raise KinrelError(f"reliability: a vectorized reliability must return shape {t.shape} for {t.size} "
                              f"covariances, got {vals.shape}")
    else:
        vals = np.array([float(reliability(model.sigma(float(ti), calibrations))) for ti in t])
    bad = ~np.isfinite(vals)
    if bad.any():
        raise KinrelError(f"reliability: expected a finite number at t = {t[bad][0]:g} h, got {vals[bad][0]}")
    return vals


def _r_of(model, reliability, t, calibrations, vectorized: bool = False) -> float:
    return float(_r_many(model, reliability, [t], calibrations, vectorized)[0])


def reliability_curve(model: CovarianceDegradation, reliability: ReliabilityFn, times,
                      calibrations: Sequence[float] = (), *, vectorized: bool = False) -> np.ndarray:
    """R(t) = reliability(Σq(t)) on a time grid.

    Parameters
    ----------
    model : CovarianceDegradation
    reliability : callable
        ``reliability(sigma_q: ndarray (n, n)) -> float`` (see ``vectorized``).
    times : array_like, shape (m,)
    calibrations : array_like, shape (c,)
    vectorized : bool
        ``reliability`` takes the whole stack (m, n, n) and returns (m,) (one call).

    Returns
    -------
    ndarray, shape (m,)
    """
    t = as_float_array(times, "times", ndim_min=1)
    return _r_many(model, reliability, t.reshape(-1), calibrations, vectorized).reshape(t.shape)


def first_crossing(
    model: CovarianceDegradation,
    reliability: ReliabilityFn,
    r_min: float,
    *,
    t_max: float,
    t_start: float = 0.0,
    calibrations: Sequence[float] = (),
    n_scan: int = 200,
    vectorized: bool = False,
) -> float | None:
    """First time in [t_start, t_max] at which R(t) falls below r_min.

    R is sampled on ``n_scan`` points (plus the calibration times) and the first sign
    change of ``R - r_min`` is refined with Brent's method. With ``vectorized`` (see
    :func:`reliability_curve`) the scan evaluates up to 256 times per call.

    Returns
    -------
    float or None
        The crossing time (hours); ``t_start`` if R is already below; None if R stays
        >= r_min up to t_max.
    """
    r_min = check_probability(r_min, "r_min", open_interval=False)
    t_max = check_positive(t_max, "t_max")
    t_start = check_nonnegative(t_start, "t_start")
    if t_max <= t_start:
        raise KinrelError(f"t_max: expected a time after t_start ({t_start:g} h), got {t_max:g}")
    c = _calibration_times(calibrations)
    grid = np.linspace(t_start, t_max, max(int(n_scan), 2))
    inside = c[(c > t_start) & (c <= t_max)]
    grid = np.unique(np.concatenate([grid, inside, np.nextafter(inside, -np.inf)]))
    fun = lambda tt: _r_of(model, reliability, tt, c, vectorized) - r_min  # noqa: E731
    chunk = _SCAN_CHUNK if vectorized else 1
    f_prev = None
    for i0 in range(0, grid.size, chunk):
        f = _r_many(model, reliability, grid[i0:i0 + chunk], c, vectorized) - r_min
        for i, f_b in enumerate(f, start=i0):
            if f_b < 0:
                if f_prev is None:
                    return float(grid[0])
                a, b = grid[i - 1], grid[i]
                if f_prev == 0:
                    return float(a)
                root, info = optimize.brentq(fun, a, b, xtol=1e-9 * max(1.0, b), full_output=True)
                if not info.converged:
                    raise KinrelError(f"first_crossing: root finding did not converge ({info.flag})")
                return float(root)
            f_prev = f_b
    return None
