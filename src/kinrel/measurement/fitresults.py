"""What an error-model fit gives: fitted sigmas with intervals and identifiability, the
cross-validation scores, and their renderings (TOML error block, study ``[errors]`` block,
text table, JSON-ready dictionary).

* :class:`ErrorModelFit` — the generic fit (:func:`kinrel.measurement.fit_error_model`).
* :class:`CrossValidation` — held-out scores per configuration.
* :class:`RobotErrorFit` — the generic fit named by robot parameters and noise terms
  (:func:`kinrel.measurement.fit_robot_error_model`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from kinrel._core.display import dataframe, field_item, parameter_frame, summary
from kinrel._core.units import ANGLE_UNITS, LENGTH_UNITS
from kinrel._core.validation import KinrelError, as_float_array, check_choice
from kinrel.geometry.model import RobotModel
from kinrel.measurement._common import _output_scales, _readonly
from kinrel.uncertainty.errormodel import ErrorModel, is_angle

__all__ = ["ErrorModelFit", "CrossValidation", "RobotErrorFit"]


@summary(field_item(lambda f: len(f.names), "parameters"), "method", "uncertainty", "rank", "deviance", "deviance_df", "deviance_p",
         "converged")
@dataclass(frozen=True)
class ErrorModelFit:
    """Parameter variances (and chosen covariances) fitted to measured pose covariances.

    Attributes
    ----------
    names : tuple of str, length m
        Parameter names.
    sigmas : numpy.ndarray, shape (m,)
        Standard deviations ``sqrt(Σq_ii)`` (parameter units).
    variances : numpy.ndarray, shape (m,)
        ``Σq_ii``.
    variance_se : numpy.ndarray, shape (m,)
        Standard errors of the variances (inf where not identifiable).
    sigma_intervals : numpy.ndarray, shape (m, 2)
        Intervals for sigma at ``level``: ``sqrt`` of ``[max(0, v - z se), v + z se]`` (Fisher)
        or bootstrap percentiles.
    covariance : numpy.ndarray, shape (m, m)
        Fitted ``Σq`` (off-diagonal only for the pairs asked for).
    correlations : tuple of (str, str, float, float)
        ``(name_i, name_j, rho, se of the covariance)`` for each fitted pair.
    method : {"ml", "nnls"}
    uncertainty : {"fisher", "bootstrap"}
    level : float
    rank : int
        Rank of the stacked design matrix (unique covariance entries × parameters).
    confounded : tuple of tuple of str
        Groups of parameters whose variances the data cannot separate.
    identifiable : numpy.ndarray of bool, shape (m,)
    deviance : float
        ``Σ_k ν_k [tr(Σ_k⁻¹S_k) − ln det(Σ_k⁻¹S_k) − d]`` (inf where Σ_k is singular).
    deviance_df : int
        ``K d(d+1)/2 − rank``; deviance ~ χ²(df) for a correct model.
    iterations : int
    converged : bool
    units : tuple of str
        Unit of each parameter, for the TOML comments ("" = none).
    """

    names: tuple[str, ...]
    sigmas: np.ndarray
    variances: np.ndarray
    variance_se: np.ndarray
    sigma_intervals: np.ndarray
    covariance: np.ndarray
    correlations: tuple[tuple[str, str, float, float], ...]
    method: str
    uncertainty: str
    level: float
    rank: int
    confounded: tuple[tuple[str, ...], ...]
    identifiable: np.ndarray
    deviance: float
    deviance_df: int
    iterations: int
    converged: bool
    units: tuple[str, ...] = ()

    def __post_init__(self):
        m = len(self.names)
        object.__setattr__(self, "names", tuple(self.names))
        for f, shape in (("sigmas", (m,)), ("variances", (m,)), ("variance_se", (m,)), ("sigma_intervals", (m, 2)),
                         ("covariance", (m, m))):
            a = as_float_array(getattr(self, f), f, finite=False)
            if a.shape != shape:
                raise KinrelError(f"{f}: expected shape {shape}, got {a.shape}")
            object.__setattr__(self, f, _readonly(a))
        ident = np.asarray(self.identifiable, dtype=bool).copy()
        ident.setflags(write=False)
        object.__setattr__(self, "identifiable", ident)
        check_choice(self.method, "method", ("ml", "nnls"))
        check_choice(self.uncertainty, "uncertainty", ("fisher", "bootstrap"))
        units = tuple(self.units) if self.units else ("",) * m
        if len(units) != m:
            raise KinrelError(f"units: expected {m} units, got {len(units)}")
        object.__setattr__(self, "units", tuple(str(u) for u in units))
        object.__setattr__(self, "correlations", tuple(tuple(c) for c in self.correlations))
        object.__setattr__(self, "confounded", tuple(tuple(g) for g in self.confounded))

    @property
    def deviance_p(self) -> float:
        """Goodness-of-fit p-value of the deviance."""
        if self.deviance_df <= 0 or not np.isfinite(self.deviance):
            return float("nan")
        return float(stats.chi2.sf(self.deviance, self.deviance_df))

    def to_dataframe(self):
        """One row per parameter as a ``pandas.DataFrame`` (needs pandas): ``parameter``, ``unit``
        (``units`` with m shown as mm and rad as deg), ``estimate`` (sigma), ``std_error`` (NaN:
        the fit gives the variance's, ``variance_se``), ``ci_low``/``ci_high`` (the sigma
        interval at ``level``), ``variance_se`` (SI), ``identifiable``."""
        return parameter_frame("ErrorModelFit", self.names, self.sigmas, units=self.units,
                               ci_low=self.sigma_intervals[:, 0], ci_high=self.sigma_intervals[:, 1],
                               extra={"variance_se": self.variance_se, "identifiable": self.identifiable})

    def to_toml(self) -> str:
        """The fit as a TOML error block.

        ``[error_model.sigma]`` lists ``name = sigma`` with a comment giving the unit and
        the interval; ``[error_model.correlation]`` lists ``"name_i:name_j" = rho`` for
        fitted pairs. Confounded groups are listed as comments. Values are in SI units.
        """
        lines = ["[error_model.sigma]"]
        for name, s, (lo, hi), u, ok in zip(self.names, self.sigmas, self.sigma_intervals, self.units,
                                            self.identifiable):
            comment = []
            if u:
                comment.append(u)
            if ok and np.isfinite(hi):
                comment.append(f"{self.level:.0%} interval [{lo:.3g}, {hi:.3g}]")
            else:
                comment.append("not identifiable")
            key = name if name.replace("_", "").isalnum() else f'"{name}"'
            lines.append(f"{key} = {s:.6g}   # " + ", ".join(comment))
        if self.correlations:
            lines.append("")
            lines.append("[error_model.correlation]")
            for a, b, rho, _ in self.correlations:
                lines.append(f'"{a}:{b}" = {rho:.6g}')
        if self.confounded:
            lines.append("# confounded (not separable): " + "; ".join(" + ".join(g) for g in self.confounded))
        return "\n".join(lines) + "\n"


@summary(field_item(lambda c: c.deviance.size, "configurations"), "mean_deviance", "expected_deviance", "rms_trace_error")
@dataclass(frozen=True)
class CrossValidation:
    """K-fold / leave-one-configuration-out cross-validation of an error-model fit.

    Attributes
    ----------
    folds : numpy.ndarray of int, shape (K,)
        Fold of each configuration.
    deviance : numpy.ndarray, shape (K,)
        Held-out Wishart deviance ``ν[tr(Σ⁻¹S) − ln det(Σ⁻¹S) − d]`` of each configuration
        under the model fitted without its fold; about ``d(d+1)/2`` when the model
        predicts well.
    trace_rel_error : numpy.ndarray, shape (K,)
        ``(tr Σ_pred − tr S) / tr S`` per configuration.
    expected_deviance : float
        ``d(d+1)/2``, the mean deviance of a correct model (ignoring estimation error).
    """

    folds: np.ndarray
    deviance: np.ndarray
    trace_rel_error: np.ndarray
    expected_deviance: float

    def __post_init__(self):
        object.__setattr__(self, "folds", np.asarray(self.folds, dtype=np.int64))
        self.folds.setflags(write=False)
        for f in ("deviance", "trace_rel_error"):
            object.__setattr__(self, f, _readonly(as_float_array(getattr(self, f), f, ndim_min=1, finite=False)))
        object.__setattr__(self, "expected_deviance", float(self.expected_deviance))

    def to_dataframe(self):
        """One row per configuration (needs pandas): ``configuration``, ``fold``, ``deviance``, ``trace_rel_error``."""
        return dataframe({"configuration": np.arange(self.folds.size), "fold": self.folds, "deviance": self.deviance,
                          "trace_rel_error": self.trace_rel_error}, "CrossValidation")

    @property
    def mean_deviance(self) -> float:
        return float(np.mean(self.deviance))

    @property
    def rms_trace_error(self) -> float:
        return float(np.sqrt(np.mean(self.trace_rel_error ** 2)))


def _term_is_angle(name: str) -> bool:
    """Whether a fitted term (robot parameter or noise term ``noise_x`` ... ``noise_rz``) is an angle."""
    return is_angle(name.replace("noise_", "tool_"))


def _fmt_value(v: float) -> str:
    """Shortest round-trip representation, valid TOML."""
    s = repr(float(v))
    return s if any(c in s for c in ".en") else s + ".0"


@summary("robot", field_item("parameters", "parameters"), "frame", "d", field_item(lambda f: f.configurations.shape[0], "configurations"),
         field_item("fit.deviance_p", "deviance_p"), field_item(lambda f: len(f.unidentifiable) or None, "unidentifiable"))
@dataclass(frozen=True)
class RobotErrorFit:
    """An error model fitted to repeated measurements of a robot at several configurations.

    Attributes
    ----------
    fit : ErrorModelFit
        The generic fit; its names are the robot parameters followed by any fitted noise
        terms (``noise_x`` ...).
    robot : str
        Robot name.
    parameters : tuple of str
        Robot parameters fitted (SI: m or rad).
    noise_names : tuple of str
        Fitted measurement-noise terms (variances per axis of the samples' frame), if any.
    frame : {"world", "tool"}
        Frame of the samples and of the Jacobian rows.
    d : int
        3 (positions) or 6 (positions and orientations).
    configurations : numpy.ndarray, shape (K, n)
    n_samples : numpy.ndarray of int, shape (K,)
    """

    fit: ErrorModelFit
    robot: str
    parameters: tuple[str, ...]
    noise_names: tuple[str, ...]
    frame: str
    d: int
    configurations: np.ndarray
    n_samples: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "parameters", tuple(self.parameters))
        object.__setattr__(self, "noise_names", tuple(self.noise_names))
        object.__setattr__(self, "configurations", _readonly(self.configurations))
        ns = np.asarray(self.n_samples, dtype=np.int64).copy()
        ns.setflags(write=False)
        object.__setattr__(self, "n_samples", ns)

    def _index(self, name: str) -> int:
        try:
            return self.fit.names.index(name)
        except ValueError:
            raise KinrelError(f"parameter: expected one of {', '.join(self.fit.names)}; got {name!r}") from None

    def to_dataframe(self):
        """One row per fitted term (robot parameters, then noise terms) as a ``pandas.DataFrame``
        (needs pandas): ``parameter``, ``unit`` (mm or deg), ``estimate`` (sigma), ``std_error``
        (NaN), ``ci_low``/``ci_high`` (the interval at ``fit.level``), ``kind`` (``"robot"`` or
        ``"noise"``), ``identifiable``."""
        f = self.fit
        return parameter_frame("RobotErrorFit", f.names, f.sigmas, units=f.units,
                               ci_low=f.sigma_intervals[:, 0], ci_high=f.sigma_intervals[:, 1],
                               extra={"kind": ["noise" if n in self.noise_names else "robot" for n in f.names],
                                      "identifiable": f.identifiable})

    @property
    def sigmas(self) -> dict[str, float]:
        """Fitted standard deviation of each robot parameter (SI)."""
        return {n: float(self.fit.sigmas[self._index(n)]) for n in self.parameters}

    @property
    def intervals(self) -> dict[str, tuple[float, float]]:
        """Interval of each sigma at ``fit.level`` (SI)."""
        return {n: tuple(float(v) for v in self.fit.sigma_intervals[self._index(n)]) for n in self.parameters}

    @property
    def noise_sigmas(self) -> dict[str, float]:
        """Fitted measurement-noise standard deviations per axis (SI), if fitted."""
        return {n: float(self.fit.sigmas[self._index(n)]) for n in self.noise_names}

    @property
    def confounded(self) -> tuple[tuple[str, ...], ...]:
        """Groups of parameters whose variances the data cannot separate."""
        return self.fit.confounded

    @property
    def unidentifiable(self) -> tuple[str, ...]:
        """Parameters in a confounded group (their sigma is not unique)."""
        return tuple(n for n, ok in zip(self.fit.names, self.fit.identifiable) if not ok)

    def error_model(self, model: RobotModel) -> ErrorModel:
        """The fitted sigmas and correlations as an :class:`ErrorModel` of ``model``."""
        corr = [(a, b, float(np.clip(r, -1, 1))) for a, b, r, _ in self.fit.correlations
                if a in self.parameters and b in self.parameters and np.isfinite(r)]
        return ErrorModel.from_spec(model, sigma=self.sigmas, correlations=corr)

    def summary(self, length_unit: str = "mm", angle_unit: str = "deg") -> str:
        """A plain-text table of the fitted sigmas (study units)."""
        ls, an = _output_scales(length_unit, angle_unit)
        f = self.fit
        lines = [f"error model fitted to {len(self.n_samples)} configurations ({int(self.n_samples.sum())} measurements, "
                 f"{self.frame} frame, method {f.method}, {f.level:.0%} {f.uncertainty} intervals)",
                 f"{'parameter':<12} {'sigma':>11} {'interval':>25}  unit"]
        for n in self.parameters + self.noise_names:
            i = self._index(n)
            s, u = (an, angle_unit) if _term_is_angle(n) else (ls, length_unit)
            lo, hi = f.sigma_intervals[i]
            iv = "not identifiable" if not f.identifiable[i] else f"[{lo * s:.4g}, {hi * s:.4g}]"
            lines.append(f"{n:<12} {f.sigmas[i] * s:>11.4g} {iv:>25}  {u}")
        for a, b, r, _ in f.correlations:
            lines.append(f"correlation {a}-{b}: {r:+.3f}")
        if f.confounded:
            lines.append("not separable: " + "; ".join(" + ".join(g) for g in f.confounded))
        lines.append(f"deviance {f.deviance:.4g} on {f.deviance_df} df (p = {f.deviance_p:.3g})")
        return "\n".join(lines)

    def to_dict(self, length_unit: str = "mm", angle_unit: str = "deg") -> dict:
        """JSON-ready dictionary in the given units."""
        ls, an = _output_scales(length_unit, angle_unit)
        f = self.fit
        rows = []
        for n in self.parameters + self.noise_names:
            i = self._index(n)
            s, u = (an, angle_unit) if _term_is_angle(n) else (ls, length_unit)
            lo, hi = f.sigma_intervals[i]
            rows.append({"name": n, "kind": "noise" if n in self.noise_names else "parameter",
                         "unit": u, "sigma": float(f.sigmas[i]) * s,
                         "interval": [float(lo) * s, float(hi) * s] if np.isfinite(hi) else None,
                         "identifiable": bool(f.identifiable[i])})
        return {
            "units": {"length": length_unit, "angle": angle_unit}, "robot": self.robot, "frame": self.frame,
            "method": f.method, "uncertainty": f.uncertainty, "level": f.level,
            "configurations": len(self.n_samples), "measurements": int(self.n_samples.sum()),
            "parameters": rows,
            "correlations": [{"a": a, "b": b, "rho": r} for a, b, r, _ in f.correlations],
            "rank": f.rank, "confounded": [list(g) for g in f.confounded],
            "deviance": f.deviance, "deviance_df": f.deviance_df, "deviance_p": f.deviance_p,
            "converged": f.converged,
        }

    def to_study_toml(self) -> str:
        """The fit as the ``[errors]`` block of a study file (``kinrel.study.parse_study``).

        Lengths go to ``[errors.sigma_mm]``, angles to ``[errors.sigma_deg]`` (exact
        round-trip values), fitted correlations to ``correlations = [[a, b, rho], ...]``
        (clipped to [-1, 1]); intervals, confounded groups and fitted noise are comments.
        """
        f = self.fit
        lines = [f"# error model fitted by kinrel to {len(self.n_samples)} configurations "
                 f"({int(self.n_samples.sum())} measurements; method {f.method}, {f.level:.0%} {f.uncertainty} intervals)",
                 f"# deviance {f.deviance:.4g} on {f.deviance_df} df (p = {f.deviance_p:.3g})",
                 "[errors]"]
        corr = [(a, b, r) for a, b, r, _ in f.correlations if a in self.parameters and b in self.parameters]
        if corr:
            lines.append("correlations = [")
            for a, b, r in corr:
                if not np.isfinite(r):
                    lines.append(f"    # [\"{a}\", \"{b}\", ?],  # not estimable (a sigma is 0)")
                    continue
                rc = float(np.clip(r, -1.0, 1.0))
                note = f"  # clipped from {r:.4g}" if rc != r else ""
                lines.append(f"    [\"{a}\", \"{b}\", {_fmt_value(rc)}],{note}")
            lines.append("]")
        if f.confounded:
            lines.append("# confounded (the data cannot separate their variances): "
                         + "; ".join(" + ".join(g) for g in f.confounded))
        for n in self.noise_names:
            i = self._index(n)
            ang = _term_is_angle(n)
            s = f.sigmas[i] / (ANGLE_UNITS["deg"] if ang else LENGTH_UNITS["mm"])
            lines.append(f"# fitted measurement noise (not a robot error): {n} = {s:.4g} {'deg' if ang else 'mm'}")
        for unit, scale, want_angle in (("mm", LENGTH_UNITS["mm"], False), ("deg", ANGLE_UNITS["deg"], True)):
            names = [n for n in self.parameters if is_angle(n) == want_angle]
            if not names:
                continue
            lines.append("")
            lines.append(f"[errors.sigma_{unit}]")
            for n in names:
                i = self._index(n)
                lo, hi = f.sigma_intervals[i]
                if f.identifiable[i] and np.isfinite(hi):
                    c = f"{f.level:.0%} interval [{lo / scale:.4g}, {hi / scale:.4g}] {unit}"
                else:
                    c = "not identifiable from these data"
                lines.append(f"{n} = {_fmt_value(f.sigmas[i] / scale)}   # {c}")
        return "\n".join(lines) + "\n"
