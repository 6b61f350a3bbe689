"""The computations a study report shows: every estimator on every target, pose clouds, checks, life data.

:func:`run_study` runs the study's estimator plus, by default, the analytic first-order
estimator and a Monte Carlo check on every target (:func:`default_methods`), samples the
exact pose clouds for the figures (:func:`pose_cloud_samples`), measures the distance from
singularities, and optionally fits a failure log and accuracy checks and draws the study's
map; the outcome is a :class:`StudyRun` that :func:`kinrel.report.html.render_html` turns
into HTML.

Warnings the run raises (besides each estimator's own):

* *near a singularity* — FANUC arms: elbow or wrist within :data:`SINGULAR_ANGLE` of a
  singular angle, or the wrist centre within :data:`SHOULDER_DISTANCE` of the J1 axis;
  every arm: the condition number of the length-scaled Jacobian above
  :data:`CONDITION_LIMIT`;
* *first-order model unreliable here* — an exact-kinematics estimate with an interval
  (Monte Carlo) and a first-order estimate (analytic) disagree beyond that interval;
* *interval not reached* — a sampling estimate whose interval is wider than requested.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.reliability import ESTIMATORS, SAMPLING_METHODS, Problem, ReliabilityResult, estimate, problems
from kinrel.uncertainty.propagation import PoseDistribution

__all__ = [
    "TargetRun",
    "StudyRun",
    "LifetimeData",
    "available_methods",
    "default_methods",
    "pose_cloud_samples",
    "pose_cloud_with_membership",
    "measured_deviations",
    "run_study",
]

#: Elbow / wrist angle from a singular configuration below which the report warns (rad).
SINGULAR_ANGLE = math.radians(10.0)
#: Wrist-centre distance from the J1 axis below which the report warns (m).
SHOULDER_DISTANCE = 0.05
#: Condition number of the length-scaled Jacobian above which the report warns.
CONDITION_LIMIT = 100.0
#: Default interval half-width of the Monte Carlo check when neither the study nor the
#: caller fixes ``samples`` or ``ci_half_width``.
CHECK_CI_HALF_WIDTH = 1e-3

Progress = Callable[[dict], None]


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class TargetRun:
    """Everything the report shows about one target.

    Attributes
    ----------
    problem : Problem
    distribution : PoseDistribution
        First-order model at the target.
    results : tuple of ReliabilityResult
        One per method that ran.
    cloud : (n, 6) float or None
        Sampled exact pose deviations (m, rad; nominal tool frame) for the figures.
    cloud_source : str
        How the cloud was produced.
    cloud_inside : (n,) bool or None
        Whether each cloud sample's pose lies in Ω.
    sensitivity : SobolResult or None
        Sobol' indices of failure per error source (exact Monte Carlo), if computed.
    singularity : dict
        ``sigma_min``, ``condition``, and for FANUC arms ``elbow_deg``, ``wrist_deg``,
        ``shoulder_m``.
    warnings : tuple of str
    """

    problem: Problem
    distribution: PoseDistribution
    results: tuple[ReliabilityResult, ...]
    cloud: np.ndarray | None
    cloud_source: str
    singularity: Mapping[str, float]
    warnings: tuple[str, ...] = ()
    cloud_inside: np.ndarray | None = None
    sensitivity: Any = None

    @property
    def name(self) -> str:
        return self.problem.name


@dataclass(frozen=True, eq=False)
class LifetimeData:
    """Optional life data: a failure log with its NHPP fit and trend test, accuracy checks with R(t).

    ``times``, ``reliability``, ``calibrations`` and ``target`` are those of the lowest-R
    target; ``forecasts`` holds every target's R(t) with its forecast band and its own
    calibration plan (dicts with ``name, times, reliability, lower, upper, calibrations``).
    """

    failure_log: Any = None
    power_law: Any = None
    nhpp: Any = None
    checks: Any = None
    degradation_fit: Any = None
    times: np.ndarray | None = None
    reliability: np.ndarray | None = None
    calibrations: tuple[float, ...] = ()
    r_min: float | None = None
    target: str | None = None
    notes: tuple[str, ...] = ()
    trend: Any = None
    forecasts: tuple[dict, ...] = ()
    gain_se: float | None = None
    sources: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class StudyRun:
    """Outcome of :func:`run_study`.

    Attributes
    ----------
    study : Study
    targets : tuple of TargetRun
    methods : tuple of str
        The methods asked for, in order.
    options : dict
        Options per method as passed to the estimators.
    elapsed_s : float
    warnings : tuple of str
        Study-level warnings (methods unavailable, ...).
    lifetime : LifetimeData or None
    measured : dict
        Target name -> measured position deviations (n, 3) (m), if given.
    reliability_map : ReliabilityMap or None
        The map of the ``[map]`` section's ``type`` (the first of ``maps``).
    maps : tuple of ReliabilityMap
        The report's maps: the joint map and the workspace (plane) map of ``[map]``.
    """

    study: Any
    targets: tuple[TargetRun, ...]
    methods: tuple[str, ...]
    options: Mapping[str, Mapping[str, Any]]
    elapsed_s: float
    warnings: tuple[str, ...] = ()
    lifetime: LifetimeData | None = None
    measured: Mapping[str, np.ndarray] = field(default_factory=dict)
    reliability_map: Any = None
    maps: tuple = ()

    @property
    def results(self) -> list[ReliabilityResult]:
        return [r for t in self.targets for r in t.results]

    @property
    def all_warnings(self) -> list[str]:
        return list(self.warnings) + [f"{t.name}: {w}" for t in self.targets for w in t.warnings]

    def summary(self) -> dict:
        """JSON-ready summary (SI)."""
        return {
            "study": self.study.name,
            "source": self.study.source,
            "methods": list(self.methods),
            "results": [r.to_dict() for r in self.results],
            "warnings": self.all_warnings,
            "elapsed_s": self.elapsed_s,
        }


# ----------------------------------------------------------------------------- methods
def available_methods() -> tuple[str, ...]:
    """Names of the estimators (the static table :data:`kinrel.reliability.registry.ESTIMATORS`)."""
    return tuple(ESTIMATORS)


def default_methods(study) -> tuple[str, ...]:
    """The study's estimator, then ``analytic`` and ``mc`` (each once, those available).

    Parameters
    ----------
    study : Study

    Returns
    -------
    tuple of str
    """
    own = str(study.estimator.get("method", "analytic"))
    out = [own]
    for m in ("analytic", "mc"):
        if m not in out and m in available_methods():
            out.append(m)
    return tuple(out)


def _method_options(study, method: str, samples, seed) -> dict:
    opts: dict = {}
    est = dict(study.estimator)
    own = est.pop("method", "analytic")
    if method == own:
        opts.update(est)
    if method in SAMPLING_METHODS:
        if samples is not None:
            opts["samples"] = int(samples)
            opts.pop("ci_half_width", None)
        elif "samples" not in opts and "ci_half_width" not in opts:
            opts["ci_half_width"] = CHECK_CI_HALF_WIDTH
        if seed is not None:
            opts["seed"] = seed
        opts.setdefault("seed", 1)
    return opts


# ----------------------------------------------------------------------------- clouds
def pose_cloud_samples(problem: Problem, n: int = 4000, seed: int | None = 0) -> tuple[np.ndarray, str]:
    """Exact pose-deviation samples of a problem, for the figures (the Monte Carlo engine's sampler).

    Parameters
    ----------
    problem : Problem
    n : int
    seed : int or None

    Returns
    -------
    x : (n, 6) float
        ``(dp, dw)`` in the nominal tool frame (m, rad).
    source : str
        Which sampler produced them.
    """
    from kinrel.reliability.montecarlo import sample_deviations

    x, _inside = sample_deviations(problem, int(n), seed)
    return np.asarray(x, dtype=float), "exact kinematics (Monte Carlo engine)"


def pose_cloud_with_membership(problem: Problem, n: int = 4000, seed: int | None = 0):
    """:func:`pose_cloud_samples` and whether each sample lies in Ω: ``(x (n, 6), inside (n,) bool, source)``."""
    from kinrel.reliability.montecarlo import sample_deviations

    x, inside = sample_deviations(problem, int(n), seed)
    return np.asarray(x, dtype=float), np.asarray(inside, dtype=bool), "exact kinematics (Monte Carlo engine)"


# ----------------------------------------------------------------------------- checks
def _singularity(model, q) -> dict:
    from kinrel.geometry.kinematics import condition_number, singularity_distances

    sd = singularity_distances(model, q)
    out = {"sigma_min": float(sd.sigma_min), "condition": float(condition_number(model, q))}
    if sd.elbow is not None:
        out.update(elbow_deg=math.degrees(float(sd.elbow)), wrist_deg=math.degrees(float(sd.wrist)),
                   shoulder_m=float(sd.shoulder))
    return out


def _singularity_warnings(s: Mapping[str, float]) -> list[str]:
    w = []
    if "elbow_deg" in s and math.radians(s["elbow_deg"]) < SINGULAR_ANGLE:
        w.append(f"near a singularity: the elbow is {s['elbow_deg']:.1f} deg from stretched/folded "
                 f"(limit {math.degrees(SINGULAR_ANGLE):.0f} deg)")
    if "wrist_deg" in s and math.radians(s["wrist_deg"]) < SINGULAR_ANGLE:
        w.append(f"near a singularity: J5 is {s['wrist_deg']:.1f} deg from the wrist singularity "
                 f"(limit {math.degrees(SINGULAR_ANGLE):.0f} deg)")
    if "shoulder_m" in s and s["shoulder_m"] < SHOULDER_DISTANCE:
        w.append(f"near a singularity: the wrist centre is {s['shoulder_m'] * 1e3:.0f} mm from the J1 axis "
                 f"(limit {SHOULDER_DISTANCE * 1e3:.0f} mm)")
    if not math.isfinite(s["condition"]) or s["condition"] > CONDITION_LIMIT:
        w.append(f"near a singularity: Jacobian condition number {s['condition']:.3g} (limit {CONDITION_LIMIT:g})")
    return w


def _agreement_warnings(results: Sequence[ReliabilityResult]) -> list[str]:
    exact = [r for r in results if r.ci is not None and r.model == "exact kinematics"]
    first = [r for r in results if r.model != "exact kinematics" and r.exact]
    w = []
    for a in first:
        for m in exact:
            lo, hi = m.ci
            if not (lo <= a.reliability <= hi):
                w.append(f"first-order model unreliable here: {a.method} R = {a.reliability:.6f} lies outside the "
                         f"{m.method} {m.confidence:.0%} interval [{lo:.6f}, {hi:.6f}] of the exact kinematics")
    return w


def _interval_warnings(r: ReliabilityResult, opts: Mapping[str, Any]) -> list[str]:
    want = opts.get("ci_half_width")
    if r.ci is not None and want is not None and "samples" not in opts and r.half_width > float(want) * (1 + 1e-9):
        return [f"interval not reached: {r.method} half-width {r.half_width:.2e} > requested {float(want):.2e} "
                f"after {r.samples or 0:,} samples"]
    return []


# ----------------------------------------------------------------------------- lifetime
def _sensitivity(p: Problem, n: int, seed: int | None) -> tuple[Any, list[str]]:
    """Sobol' indices of a target (None when they do not apply) and the warnings to show."""
    import warnings as _warnings

    from kinrel.reliability.montecarlo import sobol_indices

    with _warnings.catch_warnings():  # their warnings are in the result; the report shows them once
        _warnings.simplefilter("ignore")
        try:
            r = sobol_indices(p, n=int(n), seed=seed)
        except KinrelError as exc:  # e.g. correlations across error sources: no figure, say why
            return None, [f"Sobol' indices not computed: {exc}"]
    return r, [f"Sobol' indices: {w}" for w in r.warnings]


def _label(path) -> str:
    """The file's name, with "(synthetic)" when its header or name says it is synthetic example data."""
    if not isinstance(path, (str, Path)):
        return ""
    p = Path(path)
    synthetic = "synthetic" in p.name.lower()
    try:
        with open(p, encoding="utf-8") as fh:
            head = "".join(fh.readline() for _ in range(3))
        synthetic |= "SYNTHETIC" in head.upper()
    except (OSError, UnicodeDecodeError):  # not text: read_failure_log says so
        pass
    return p.name + (" (SYNTHETIC example data)" if synthetic else "")


def _lifetime(study, targets: Sequence[TargetRun], failure_log, accuracy_checks, r_min, horizon) -> LifetimeData:
    from kinrel import lifetime as lt

    notes: list[str] = []
    log = fit = nhpp = checks = dfit = times = rel = trend = None
    cals: tuple[float, ...] = ()
    target = None
    forecasts: list[dict] = []
    sources = [s for s in (_label(failure_log), _label(accuracy_checks)) if s]
    gain_se = None
    if failure_log is not None:
        log = lt.read_failure_log(failure_log) if isinstance(failure_log, (str, Path)) else failure_log
        fit = lt.fit_power_law(log)
        nhpp = lt.nhpp_plot_data(log, fit)
        trend = lt.laplace_test(log)
    spec = None
    if accuracy_checks is None and "degradation" in study.raw:
        from kinrel.study.forecast import degradation_spec

        spec = degradation_spec(study)
        if isinstance(study.raw["degradation"], Mapping) and study.raw["degradation"].get("accuracy_checks"):
            src = Path(study.source).parent / str(study.raw["degradation"]["accuracy_checks"])
            sources.append(_label(src))
    if accuracy_checks is not None or spec is not None:
        from kinrel.lifetime.planning import forecast_reliability
        from kinrel.study import covariance_reliability

        if spec is not None:
            dfit = spec.fit
            gain_se = spec.gain_se
            model = lt.CovarianceDegradation(study.errors.covariance, spec.gain, spec.shape, spec.scale,
                                             gamma=spec.gamma, reset=spec.reset)
            r_min = spec.r_min if r_min is None else r_min
            horizon = spec.horizon if horizon is None else horizon
            notes.append(f"Degradation from the study's [degradation] section: Φ(t) a Weibull CDF with k = {spec.shape:g}, "
                         f"η = {spec.scale:g} h; degradation gain g = {spec.gain:.4g} ± {spec.gain_se:.2g} "
                         f"({spec.source}); calibration keeps γ = {spec.gamma:g} of Σq ({spec.reset} reset).")
        else:
            checks = lt.read_accuracy_checks(accuracy_checks) if isinstance(accuracy_checks, (str, Path)) else accuracy_checks
            pre = lt.PAPER_DEGRADATION
            dfit = lt.fit_degradation(checks.hours, checks.values, model="weibull", shape=pre.shape, scale=pre.scale)
            gain_se = float(dfit.relative_gain_se)
            notes.append(f"Degradation shape Φ(t): Weibull CDF with k = {pre.shape:g}, η = {pre.scale:g} h (the paper's "
                         f"preset); degradation gain g fitted to the accuracy checks; calibration keeps γ = {pre.gamma:g} "
                         "of Σq.")
            model = dfit.to_model(study.errors.covariance, gamma=pre.gamma)
        end = float(horizon) if horizon else max(3.0 * float(checks.hours.max()), 1.0)
        worst = min(targets, key=lambda t: min((r.reliability for r in t.results), default=1.0))
        target = worst.name
        for t in targets:
            reliability = covariance_reliability(study.tolerance, t.distribution.jacobian, t.distribution.mean)
            tc: tuple[float, ...] = ()
            if r_min is not None:
                try:
                    sched = lt.recalibration_schedule(model, reliability, float(r_min), horizon=end, n_scan=60,
                                                      vectorized=True)
                    tc = tuple(float(c) for c in sched.times)
                except KinrelError as exc:
                    notes.append(f"{t.name}: no calibration plan: {exc}")
            tt = np.linspace(0.0, end, 241)
            tt = np.unique(np.concatenate([tt, np.array(tc), np.array(tc) - 1e-6 * end]).clip(0, end))
            if gain_se:
                fc = forecast_reliability(model, reliability, tt, gain_se=float(gain_se), calibrations=tc,
                                          vectorized=True)
                r_t, lo, hi = fc.reliability, fc.lower, fc.upper
            else:
                r_t = lt.reliability_curve(model, reliability, tt, tc, vectorized=True)
                lo = hi = None
            forecasts.append({"name": t.name, "times": tt, "reliability": r_t, "lower": lo, "upper": hi,
                              "calibrations": tc})
            if t is worst:
                times, rel, cals = tt, r_t, tc
    return LifetimeData(log, fit, nhpp, checks, dfit, times, rel, cals, r_min, target, tuple(notes), trend,
                        tuple(forecasts), gain_se, tuple(sources))


def measured_deviations(study, target: str, path, *, columns=None) -> np.ndarray:
    """Measured tool-point deviations (n, 3) of a target in its nominal tool frame (m).

    The file (docs/measurement.md) must be registered to the World frame. The deviations
    are taken from the measured mean and rotated into the target's nominal tool frame, so
    that their covariance compares with the first-order model's position covariance.
    """
    from kinrel.geometry.kinematics import fk
    from kinrel.measurement import read_measurements

    t = study.target(target)
    ms = read_measurements(path, columns=columns)
    ids = list(ms.pose_ids)
    pid = target if target in ids else (ids[0] if len(ids) == 1 else None)
    if pid is None:
        raise KinrelError(f"measured {target}: {path} holds poses {', '.join(ids)}; expected one pose or one named {target!r}")
    P = ms.pose(pid).positions
    R = fk(study.model, t.q)[:3, :3]
    return (P - P.mean(axis=0)) @ R


# ----------------------------------------------------------------------------- run
def run_study(
    study,
    *,
    methods: Sequence[str] | None = None,
    samples: int | None = None,
    seed: int | None = 0,
    cloud_samples: int = 4000,
    target: str | None = None,
    failure_log=None,
    accuracy_checks=None,
    r_min: float | None = None,
    horizon: float | None = None,
    measured: Mapping[str, Any] | None = None,
    map_size: int = 80,
    sensitivity_samples: int = 20_000,
    progress: Progress | None = None,
) -> StudyRun:
    """Run the estimators a report shows on every target of a study.

    Parameters
    ----------
    study : Study
    methods : sequence of str, optional
        Estimators to run (default :func:`default_methods`). A method that is not
        installed or fails on a target is reported as a warning, not raised.
    samples : int, optional
        Exact sample count for the sampling methods (no stopping rule).
    seed : int, optional
        Seed of the sampling methods and of the pose clouds.
    cloud_samples : int
        Exact pose samples per target for the cloud figures (0: none).
    target : str, optional
        Only this target.
    failure_log : path or FailureLog, optional
        Adds the cumulative failure curve with the fitted power-law NHPP.
    accuracy_checks : path or AccuracyChecks, optional
        Adds R(t) of the worst target under the fitted degradation.
    r_min : float, optional
        Required reliability: drawn on the figures; with accuracy checks it sets the
        calibration plan.
    horizon : float, optional
        End of the R(t) plot (h); default three times the last check.
    measured : mapping target name -> array (n, 3), optional
        Measured position deviations (m, nominal tool frame) to compare with the model.
    map_size : int
        When the study has a ``[map]`` section, its analytic joint map and workspace
        (plane) map are drawn on grids of at most ``map_size`` x ``map_size`` cells, with the
        keep-out of ``[map.keep_out]`` (0: no map).
    sensitivity_samples : int
        Rows N of the Sobol' pick-freeze matrices per target
        (:func:`kinrel.reliability.montecarlo.sobol_indices`: N (G + 2) exact evaluations for G
        error sources; 0: no sensitivity figure).
    progress : callable, optional
        Called with ``{"label", "fraction"}`` dicts.

    Returns
    -------
    StudyRun
    """
    t_start = time.perf_counter()
    methods = tuple(default_methods(study) if not methods else dict.fromkeys(methods))
    avail = available_methods()
    warn: list[str] = []
    for m in methods:
        if m not in avail:
            warn.append(f"estimator {m!r} is not available in this installation (available: "
                        f"{', '.join(avail) or 'none'}); it was skipped")
    run_methods = [m for m in methods if m in avail]
    options = {m: _method_options(study, m, samples, seed) for m in methods}
    probs = problems(study, target)
    steps = max(1, len(probs) * (len(run_methods) + (1 if cloud_samples else 0) + (1 if sensitivity_samples else 0)))
    done = 0

    def report(label, frac=0.0):
        if progress is not None:
            progress({"label": label, "fraction": (done + frac) / steps})

    out = []
    for p in probs:
        tw: list[str] = []
        results: list[ReliabilityResult] = []
        for m in run_methods:
            report(f"{p.name}: {m}")

            def inner(info, _m=m, _p=p):
                report(f"{_p.name}: {_m}", min(max(float(info.get("fraction", 0.0)), 0.0), 1.0))

            try:
                r = estimate(p, m, progress=inner, **options[m])
            except KinrelError as exc:  # the method does not apply to this problem (a bug propagates)
                tw.append(f"{m} failed: {exc}")
                r = None
            if r is not None:
                results.append(r)
                tw += [f"{m}: {w}" for w in r.warnings]
                tw += _interval_warnings(r, options[m])
            done += 1
        sing = _singularity(study.model, p.q)
        tw = _singularity_warnings(sing) + _agreement_warnings(results) + tw
        cloud, inside, source = None, None, "none"
        if cloud_samples:
            report(f"{p.name}: pose cloud")
            cloud, inside, source = pose_cloud_with_membership(p, cloud_samples, 1 if seed is None else seed)
            done += 1
        sobol = None
        if sensitivity_samples:
            report(f"{p.name}: Sobol' indices")
            sobol, sw = _sensitivity(p, sensitivity_samples, seed)
            tw += sw
            done += 1
        out.append(TargetRun(p, p.first_order, tuple(results), cloud, source, sing, tuple(tw), inside, sobol))
    life = None
    if failure_log is not None or accuracy_checks is not None or "degradation" in study.raw:
        report("life data", 0.0)
        life = _lifetime(study, out, failure_log, accuracy_checks, r_min, horizon)
    meas = {}
    for k, v in (measured or {}).items():
        study.target(k)
        meas[str(k)] = np.asarray(v, dtype=float)
    maps = []
    if map_size and "map" in study.raw:
        from kinrel.study.maps import map_keep_out, map_settings, study_map

        cfg = map_settings(study)
        size = [min(int(n), int(map_size)) for n in cfg.get("size", [map_size, map_size])]
        first = cfg.get("type", "joints")
        keep = map_keep_out(study)
        for kind in (first, "plane" if first == "joints" else "joints"):
            report(f"reliability map ({kind})", 0.0)
            try:
                maps.append(study_map(study, kind=kind, size=size, method="analytic", keep_out=keep, validity=True))
            except KinrelError as exc:
                if kind == first:
                    raise
                warn.append(f"the {kind} map of [map] was not drawn: {exc}")
    return StudyRun(study, tuple(out), methods, options, time.perf_counter() - t_start, tuple(warn), life, meas,
                    maps[0] if maps else None, tuple(maps))

