"""Per robot and over the fleet: degradation since the last calibration, R(t), alerts, failure intensity.

For each robot with a study (its error model Σq(0), targets, tolerance and ``[degradation]``
shape k, scale η and R_min, :func:`kinrel.study.forecast.degradation_spec`):

1. **Epoch.** The checks at or after the last calibration ``c`` (all checks when there is
   none). Their measure y (mm², :mod:`kinrel.fleet.store`) is fitted by
   :func:`kinrel.lifetime.fit_degradation` (``y = a + b Φ(t)``, Φ the Weibull CDF of the
   study's k, η, in operating hours since commissioning).
2. **Σq(t).** Proportional growth (the model of :mod:`kinrel.lifetime.degradation` with
   D = Σq(0)): ``Σq(t) = m(t) Σq(0)`` with ``m(t) = m_c + β (Φ(t) - Φ(c))``, ``β = b / y0``,
   ``m_c = ŷ(c) / y0``, where ``y0`` is the measure at commissioning: the intercept of the fit
   to the checks before the first calibration (with no calibration ``y0 = a``, so ``m_c = 1``,
   ``β = b / a`` and ``Σq(t)`` is exactly :class:`~kinrel.lifetime.CovarianceDegradation`, as
   ``kinrel forecast`` builds it from the same checks). The gain's standard error is the
   fit's (``relative_gain_se`` in the first epoch, ``slope_se / y0`` after a calibration).
3. **R(t)** per target: the analytic R of ``N(μ, J Σq(t) J^T)`` in the study's tolerance
   (:func:`kinrel.study.forecast.target_reliability`); curves with the forecast band by
   :func:`kinrel.lifetime.forecast_reliability`, the first crossing of R_min by
   :func:`kinrel.lifetime.first_crossing`. The fleet status takes a shortcut with the same
   result: R depends on t only through m(t), so the m* with R(m* Σq(0)) = R_min is found
   once per study and target (``first_crossing`` over m) and each robot's crossing solves
   ``m(t) = m*`` in closed form.
4. **Alerts**, each with its reason: ``growth`` (the paper's trigger: the fitted measure grew
   by more than ``growth_limit``, default 20 %, since the calibration), ``forecast``
   (R < R_min within ``within_h`` operating hours of the last check), ``below`` (R < R_min
   at the last check). The next recalibration date converts the earliest crossing to a date
   with the robot's recent operating hours per day.

Failure intensity: Crow-AMSAA per robot (:func:`kinrel.lifetime.fit_power_law`), Nelson's
MCF over the fleet and the shared-intensity test (:mod:`kinrel.fleet.intensity`).
"""
from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import math
import time
import tomllib
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from kinrel._core.validation import KinrelError, check_nonnegative, check_positive, check_probability
from kinrel.fleet.intensity import mean_cumulative_function, shared_intensity_test
from kinrel.fleet.records import FleetData, RobotData, load_fleet
from kinrel.lifetime import first_crossing, fit_degradation, fit_power_law, forecast_reliability, weibull_phi

__all__ = ["Alert", "TargetStatus", "RobotStatus", "FleetStatus", "robot_status", "fleet_status", "RobotForecast",
           "fleet_forecast", "robot_forecast"]

#: Fields of a study's [degradation] section that name files or validation runs of a single
#: study; the fleet takes its checks from the database instead.
_FILE_FIELDS = ("accuracy_checks", "value_column", "time_column", "horizon_validation_h", "gain", "gain_se")


# ----------------------------------------------------------------------------- the study of a robot
@dataclass(frozen=True, eq=False)
class _Setup:
    study: Any
    spec: Any
    sigma0: np.ndarray


@functools.lru_cache(maxsize=64)
def _setup(text: str, path: str) -> _Setup:
    from kinrel.study.files import parse_study
    from kinrel.study.forecast import degradation_spec

    raw = tomllib.loads(text)
    deg = {k: v for k, v in dict(raw.get("degradation", {})).items() if k not in _FILE_FIELDS}
    if not deg:
        raise KinrelError(f"study {path}: no [degradation] section (shape, scale_h, r_min); see docs/fleet.md")
    raw["degradation"] = {**deg, "gain": 0.0}
    study = parse_study(raw, source=path)
    spec = degradation_spec(study)
    study.errors.require_gaussian("the fleet forecast (analytic R at each time)")
    return _Setup(study, spec, np.asarray(study.errors.covariance, dtype=float))


def _robot_setup(robot: RobotData) -> _Setup | None:
    if not robot.study_toml:
        return None
    return _setup(robot.study_toml, robot.study_path or "<db>")


@functools.lru_cache(maxsize=256)
def _reliability(text: str, path: str, name: str, q: tuple[float, ...]):
    from kinrel.study.forecast import target_reliability

    return target_reliability(_setup(text, path).study, np.asarray(q), name)


@dataclass(frozen=True)
class _Scale:
    """Σ = m Σq(0): a duck-typed degradation "model" whose time axis is the multiplier m."""

    sigma0: np.ndarray

    def sigma(self, m, calibrations=()):
        return np.asarray(m, dtype=float)[..., None, None] * self.sigma0


#: Multipliers m = 2**-4 .. 2**12 tried in turn (three batched calls at most) to bracket m*;
#: very wide covariances are the slow ones for the analytic engine, so they come last.
_M_STEPS = (2.0 ** np.arange(-4, 3), 2.0 ** np.arange(3, 6), 2.0 ** np.arange(6, 13))


@functools.lru_cache(maxsize=1024)
def _threshold(text: str, path: str, name: str, q: tuple[float, ...], r_min: float) -> float | None:
    """m* with R(m* Σq(0)) = r_min, the first crossing in m (None: R stays >= r_min up to m = 4096).

    The bracket comes from doubling m; :func:`kinrel.lifetime.first_crossing` refines it (a
    scan and Brent's method) on the duck-typed model Σ = m Σq(0).
    """
    rel = _reliability(text, path, name, q)
    sig = _setup(text, path).sigma0
    for k, ms in enumerate(_M_STEPS):
        below = np.nonzero(np.asarray(rel(ms[:, None, None] * sig)) < r_min)[0]
        if below.size:
            i = int(below[0])
            hi = float(ms[i])
            lo = 1e-6 if (k == 0 and i == 0) else hi / 2
            return first_crossing(_Scale(sig), rel, r_min, t_start=lo, t_max=hi, n_scan=8, vectorized=True)
    return None


@dataclass(frozen=True)
class _Epoch:
    """Σq(t) = (level + gain (Φ(t) - Φ(start))) Σq(0) for t >= start (duck-typed for kinrel.lifetime)."""

    sigma0: np.ndarray
    level: float
    gain: float
    shape: float
    scale: float
    start: float

    def multiplier(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.level + self.gain * (weibull_phi(t, self.shape, self.scale) - weibull_phi(self.start, self.shape, self.scale))

    def sigma(self, t, calibrations=()):
        return self.multiplier(t)[..., None, None] * self.sigma0

    def with_gain(self, gain: float) -> "_Epoch":
        return replace(self, gain=float(gain))

    def crossing(self, m_star: float | None) -> float | None:
        """First t >= start with multiplier(t) >= m_star (None: never)."""
        if m_star is None:
            return None
        if self.level >= m_star:
            return self.start
        if self.gain <= 0:
            return None
        phi = float(weibull_phi(self.start, self.shape, self.scale)) + (m_star - self.level) / self.gain
        if phi >= 1:
            return None
        return float(self.scale * (-math.log1p(-phi)) ** (1.0 / self.shape))


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Alert:
    """A reason to act: ``kind`` in {"growth", "forecast", "below"}, the target (or "") and why."""

    kind: str
    target: str
    message: str

    def to_dict(self) -> dict:
        return dict(vars(self))


@dataclass(frozen=True)
class TargetStatus:
    """One target: R at the last check, first time below R_min (hours, None: not before t_max)."""

    name: str
    r_now: float
    crossing_h: float | None
    m_star: float | None

    def to_dict(self) -> dict:
        return {"name": self.name, "r_now": self.r_now, "time_below_r_min_h": self.crossing_h}


@dataclass(frozen=True)
class RobotStatus:
    """The state of one robot (see the module docstring); ``urgency`` sorts the fleet table."""

    serial: str
    model: str
    cell: str
    n_checks: int
    last_check: str | None
    last_hours: float | None
    epoch_start_h: float
    n_epoch_checks: int
    growth: float | None
    fit: dict | None
    r_min: float | None
    t_max: float | None
    targets: tuple[TargetStatus, ...]
    next_recalibration_h: float | None
    next_recalibration_date: str | None
    alerts: tuple[Alert, ...]
    n_failures: int
    crow_amsaa: dict | None
    notes: tuple[str, ...] = ()
    urgency: tuple = field(default=(), compare=False)

    @property
    def overdue(self) -> bool:
        """The next recalibration falls at or before the last check's operating hours (it is due now)."""
        return (self.next_recalibration_h is not None and self.last_hours is not None
                and self.next_recalibration_h <= self.last_hours)

    def to_dict(self) -> dict:
        return {"serial": self.serial, "model": self.model, "cell": self.cell, "n_checks": self.n_checks,
                "last_check": self.last_check, "last_hours": self.last_hours, "epoch_start_h": self.epoch_start_h,
                "n_epoch_checks": self.n_epoch_checks, "growth": self.growth, "fit": self.fit, "r_min": self.r_min,
                "targets": [t.to_dict() for t in self.targets], "next_recalibration_h": self.next_recalibration_h,
                "next_recalibration_date": self.next_recalibration_date, "overdue": self.overdue,
                "alerts": [a.to_dict() for a in self.alerts], "n_failures": self.n_failures, "crow_amsaa": self.crow_amsaa,
                "notes": list(self.notes)}


@dataclass(frozen=True, eq=False)
class FleetStatus:
    """Every robot's status, most urgent first, and the fleet's failure intensity."""

    robots: tuple[RobotStatus, ...]
    settings: dict
    mcf: Any
    shared_intensity: Any
    notes: tuple[str, ...]
    elapsed_s: float

    def robot(self, serial: str) -> RobotStatus:
        for r in self.robots:
            if r.serial == serial:
                return r
        raise KinrelError(f"serial: unknown robot {serial!r}")

    def to_dict(self) -> dict:
        return {"settings": self.settings, "n_robots": len(self.robots),
                "n_alerts": sum(1 for r in self.robots if r.alerts),
                "robots": [r.to_dict() for r in self.robots],
                "mcf": None if self.mcf is None else self.mcf.to_dict(),
                "shared_intensity": None if self.shared_intensity is None else self.shared_intensity.to_dict(),
                "notes": list(self.notes), "elapsed_s": self.elapsed_s}


# ----------------------------------------------------------------------------- per robot
def _settings(growth_limit, within_h, r_min, confidence) -> dict:
    return {"growth_limit": check_nonnegative(growth_limit, "growth_limit"),
            "within_h": check_positive(within_h, "within_h"),
            "r_min": None if r_min is None else check_probability(r_min, "r_min"),
            "confidence": check_probability(confidence, "confidence")}


def _epoch_fit(robot: RobotData, setup: _Setup | None):
    """(epoch start, epoch checks, fit dict or None, _Epoch or None, notes)."""
    cal = [c["hours"] for c in robot.calibrations]
    start = float(cal[-1]) if cal else 0.0
    chk = robot.checks
    ep = [c for c in chk if c["hours"] >= start] if cal else list(chk)
    notes = []
    if setup is None:
        notes.append("no study file: R(t) and the forecast need one (kinrel fleet add-robot --study)")
    if len(ep) < 3:
        notes.append(f"{len(ep)} check(s) since {'the calibration at %g h' % start if cal else 'commissioning'}: "
                     "the degradation fit needs 3")
        return start, ep, None, None, notes
    if setup is None:
        t = np.array([c["hours"] for c in ep])
        y = np.array([c["measure"] for c in ep])
        fit = fit_degradation(t, y, model="linear")
        return start, ep, {"model": "linear", "intercept": fit.intercept, "slope": fit.slope,
                           "y_start": float(fit.predict(start)), "y_last": float(fit.predict(t[-1]))}, None, notes
    spec = setup.spec
    t = np.array([c["hours"] for c in ep])
    y = np.array([c["measure"] for c in ep])
    fit = fit_degradation(t, y, model="weibull", shape=spec.shape, scale=spec.scale, confidence=0.95)
    if not cal:
        y0, gain, gain_se = fit.intercept, fit.relative_gain, fit.relative_gain_se
    else:
        first = [c for c in chk if c["hours"] < cal[0]]
        if len(first) >= 3:
            f0 = fit_degradation([c["hours"] for c in first], [c["measure"] for c in first], model="weibull",
                                 shape=spec.shape, scale=spec.scale)
            y0 = f0.intercept
        elif first:
            y0 = float(first[0]["measure"])
            notes.append("fewer than 3 checks before the first calibration: the commissioning measure is the first check")
        else:
            y0 = float(fit.predict(start))
            notes.append("no check before the first calibration: taken as restoring the commissioning state")
        gain, gain_se = fit.slope / y0, fit.slope_se / y0
    y_start = float(fit.predict(start))
    if y0 <= 0 or y_start <= 0:
        notes.append(f"the fit gives a measure <= 0 (commissioning {y0:.3g}, epoch start {y_start:.3g}): no forecast")
        return start, ep, None, None, notes
    model = _Epoch(setup.sigma0, y_start / y0, float(gain), spec.shape, spec.scale, start)
    d = {"model": "weibull", "intercept": fit.intercept, "slope": fit.slope, "r2": fit.r2, "y0": y0,
         "y_start": y_start, "y_last": float(fit.predict(t[-1])), "gain": float(gain), "gain_se": float(gain_se),
         "level": model.level, "shape": spec.shape, "scale_h": spec.scale}
    return start, ep, d, model, notes


def _date_at(robot_checks: Sequence[dict], hours: float) -> str | None:
    """Calendar date of an operating-hours value from the robot's recent hours per day."""
    pts = list(robot_checks)[-12:]
    if len(pts) < 2:
        return None
    t0 = _dt.datetime.fromisoformat(pts[0]["time"])
    t1 = _dt.datetime.fromisoformat(pts[-1]["time"])
    days = (t1 - t0).total_seconds() / 86400.0
    dh = pts[-1]["hours"] - pts[0]["hours"]
    if days <= 0 or dh <= 0:
        return None
    when = t1 + _dt.timedelta(days=(hours - pts[-1]["hours"]) * days / dh)
    return when.strftime("%Y-%m-%d")


def _crow(robot: RobotData, end: float | None) -> dict | None:
    ft = [f["hours"] for f in robot.failures]
    if not ft or end is None:
        return None
    try:
        fit = fit_power_law(ft, end_time=max(end, max(ft)))
    except KinrelError as exc:
        return {"n_failures": len(ft), "error": str(exc)}
    return {"n_failures": fit.n_failures, "beta": fit.beta, "lam": fit.lam, "beta_ci": list(fit.beta_ci),
            "end_h": fit.end_time, "truncation": fit.truncation, "intensity_per_1000h": float(fit.intensity(fit.end_time)) * 1e3}


def _end_hours(robot: RobotData) -> float | None:
    vals = [c["hours"] for c in robot.checks] + [f["hours"] for f in robot.failures] + [k["hours"] for k in robot.calibrations]
    return max(vals) if vals and max(vals) > 0 else None


def _robot_core(robot: RobotData, settings: dict):
    setup = _robot_setup(robot)
    start, ep, fit, model, notes = _epoch_fit(robot, setup)
    last = robot.checks[-1] if robot.checks else None
    r_min = t_max = None
    if setup is not None:
        r_min = settings["r_min"] if settings["r_min"] is not None else setup.spec.r_min
        if last is not None:
            t_max = max(setup.spec.horizon, last["hours"] + settings["within_h"])
    return setup, start, ep, fit, model, notes, last, r_min, t_max


def _finish(robot, settings, start, ep, fit, notes, last, r_min, t_max, tstats) -> RobotStatus:
    alerts = []
    growth = None
    if fit is not None:
        growth = fit["y_last"] / fit["y_start"] - 1.0
    elif len(ep) >= 2:
        growth = ep[-1]["measure"] / ep[0]["measure"] - 1.0
    since = f"the calibration at {start:g} h" if robot.calibrations else "commissioning"
    if growth is not None and growth > settings["growth_limit"]:
        alerts.append(Alert("growth", "", f"σ² grew {100 * growth:.0f} % since {since} "
                                          f"(limit {100 * settings['growth_limit']:.0f} %): recalibrate"))
    crossings = []
    for ts in tstats:
        if ts.r_now < r_min:
            alerts.append(Alert("below", ts.name, f"R({ts.name}) = {ts.r_now:.4f} < R_min = {r_min:g} at the last check "
                                                  f"({last['hours']:g} h)"))
        elif ts.crossing_h is not None and ts.crossing_h <= last["hours"] + settings["within_h"]:
            alerts.append(Alert("forecast", ts.name, f"R({ts.name}) falls below R_min = {r_min:g} at {ts.crossing_h:,.0f} h, "
                                                     f"within {settings['within_h']:g} h of the last check ({last['hours']:,.0f} h)"))
        if ts.crossing_h is not None:
            crossings.append(ts.crossing_h)
    nxt = min(crossings) if crossings else None
    date = _date_at(ep if len(ep) >= 2 else robot.checks, nxt) if nxt is not None else None
    to_go = (nxt - last["hours"]) if (nxt is not None and last is not None) else math.inf
    urgency = (0 if alerts else 1, to_go, -(growth if growth is not None else -math.inf), robot.serial)
    return RobotStatus(robot.serial, robot.model, robot.cell, len(robot.checks), None if last is None else last["time"],
                       None if last is None else last["hours"], start, len(ep), growth, fit, r_min, t_max, tuple(tstats),
                       nxt, date, tuple(alerts), len(robot.failures), _crow(robot, _end_hours(robot)), tuple(notes), urgency)


def robot_status(robot: RobotData, *, growth_limit: float = 0.2, within_h: float = 1000.0, r_min: float | None = None,
                 confidence: float = 0.95) -> RobotStatus:
    """The status of one robot (fit, R at the last check, crossings, alerts); see the module docstring."""
    return _statuses([robot], _settings(growth_limit, within_h, r_min, confidence))[0]


def _statuses(robots: Sequence[RobotData], settings: dict) -> list[RobotStatus]:
    cores = [_robot_core(r, settings) for r in robots]
    # R at the last check: one vectorized call per (study, target) over all robots that use it
    groups: dict[tuple, list[tuple[int, float]]] = {}
    for i, (robot, core) in enumerate(zip(robots, cores)):
        setup, start, ep, fit, model, notes, last, r_min, t_max = core
        if model is None or last is None:
            continue
        m_now = float(model.multiplier(last["hours"]))
        for tg in robot.targets:
            key = (robot.study_toml, robot.study_path or "<db>", tg["name"], tuple(tg["q"]), r_min)
            groups.setdefault(key, []).append((i, m_now))
    r_now: dict[tuple[int, str], float] = {}
    for key, items in groups.items():
        rel = _reliability(*key[:4])
        sig = _setup(key[0], key[1]).sigma0
        m = np.array([x for _, x in items])
        vals = np.asarray(rel(m[:, None, None] * sig), dtype=float)
        for (i, _), v in zip(items, vals):
            r_now[(i, key[2])] = float(v)
    out = []
    for i, (robot, core) in enumerate(zip(robots, cores)):
        setup, start, ep, fit, model, notes, last, r_min, t_max = core
        tstats = []
        if model is not None and last is not None:
            for tg in robot.targets:
                m_star = _threshold(robot.study_toml, robot.study_path or "<db>", tg["name"], tuple(tg["q"]), r_min)
                cross = model.crossing(m_star)
                if cross is not None and cross > t_max:
                    cross = None
                tstats.append(TargetStatus(tg["name"], r_now[(i, tg["name"])], cross, m_star))
        out.append(_finish(robot, settings, start, ep, fit, list(notes), last, r_min, t_max, tstats))
    return out


def fleet_status(engine_or_data, *, growth_limit: float = 0.2, within_h: float = 1000.0, r_min: float | None = None,
                 confidence: float = 0.95, serials: Sequence[str] | None = None) -> FleetStatus:
    """Every robot's status, sorted by urgency, with the fleet's MCF and shared-intensity test.

    Parameters
    ----------
    engine_or_data : Engine or FleetData
        An open fleet database (:func:`kinrel.fleet.open_db`) or data already read.
    growth_limit : float
        The paper's trigger: relative growth of σ² since the calibration (0.2 = 20 %).
    within_h : float
        The forecast trigger's horizon (operating hours after the last check).
    r_min : float, optional
        Required reliability; default each study's ``[degradation] r_min``.
    confidence : float
        Of the MCF bounds.
    serials : sequence of str, optional
        Only these robots.

    Returns
    -------
    FleetStatus
    """
    t0 = time.perf_counter()
    settings = _settings(growth_limit, within_h, r_min, confidence)
    data = engine_or_data if isinstance(engine_or_data, FleetData) else load_fleet(engine_or_data, serials)
    sts = sorted(_statuses(data.robots, settings), key=lambda s: s.urgency)
    mcf, shared, notes = _intensity(data.robots, settings["confidence"])
    return FleetStatus(tuple(sts), settings, mcf, shared, tuple(notes), time.perf_counter() - t0)


def _intensity(robots: Sequence[RobotData], confidence: float):
    ft, ends = [], []
    for r in robots:
        end = _end_hours(r)
        if end is not None:
            ft.append([f["hours"] for f in r.failures])
            ends.append(end)
    notes = []
    mcf = shared = None
    if ends and any(len(f) for f in ft):
        mcf = mean_cumulative_function(ft, ends, confidence=confidence)
        try:
            shared = shared_intensity_test(ft, ends)
        except KinrelError as exc:
            notes.append(f"shared-intensity test not done: {exc}")
    else:
        notes.append("no failures recorded: no MCF")
    return mcf, shared, notes


# ----------------------------------------------------------------------------- forecasts (curves)
@dataclass(frozen=True, eq=False)
class RobotForecast:
    """R(t) curves with their forecast band for one robot's targets (current epoch).

    Attributes
    ----------
    serial : str
    times : ndarray, shape (m,)
        Operating hours from the epoch start to t_max.
    targets : tuple of str
    reliability, lower, upper : ndarray, shape (n_targets, m)
    crossing_h : ndarray, shape (n_targets,)
        First time below R_min by :func:`kinrel.lifetime.first_crossing` (NaN: none before t_max).
    r_min : float
    """

    serial: str
    times: np.ndarray
    targets: tuple
    reliability: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    crossing_h: np.ndarray
    r_min: float
    confidence: float

    def to_dict(self) -> dict:
        return {"serial": self.serial, "r_min": self.r_min, "confidence": self.confidence, "times_h": self.times,
                "targets": [{"name": n, "time_below_r_min_h": self.crossing_h[j], "reliability": self.reliability[j],
                             "lower": self.lower[j], "upper": self.upper[j]} for j, n in enumerate(self.targets)]}


def _forecast_job(robot: RobotData, settings: dict, n_times: int) -> dict | None:
    setup, start, ep, fit, model, notes, last, r_min, t_max = _robot_core(robot, settings)
    if model is None or last is None:
        return None
    return {"serial": robot.serial, "text": robot.study_toml, "path": robot.study_path or "<db>",
            "targets": [(t["name"], tuple(t["q"])) for t in robot.targets], "model": model, "gain_se": fit["gain_se"],
            "r_min": r_min, "t_max": t_max, "n_times": n_times, "confidence": settings["confidence"]}


def _forecast_one(job: dict) -> dict:
    model = job["model"]
    times = np.linspace(model.start, job["t_max"], job["n_times"])
    rows = {"reliability": [], "lower": [], "upper": [], "crossing": []}
    for name, q in job["targets"]:
        rel = _reliability(job["text"], job["path"], name, q)
        fc = forecast_reliability(model, rel, times, gain_se=job["gain_se"], confidence=job["confidence"], vectorized=True)
        cr = first_crossing(model, rel, job["r_min"], t_start=model.start, t_max=job["t_max"], vectorized=True)
        rows["reliability"].append(fc.reliability)
        rows["lower"].append(fc.lower)
        rows["upper"].append(fc.upper)
        rows["crossing"].append(np.nan if cr is None else cr)
    return {"times": times, **{k: np.asarray(v, dtype=float) for k, v in rows.items()}}


def _forecast_chunk(jobs: list, start: int, stop: int) -> dict:
    """One chunk of robots for :func:`kinrel.workspace.run_chunks` (arrays padded with NaN to the most targets)."""
    res = [_forecast_one(j) for j in jobs[start:stop]]
    nt = max(len(j["targets"]) for j in jobs)
    m = jobs[0]["n_times"]
    out = {"times": np.full((stop - start, m), np.nan), "crossing": np.full((stop - start, nt), np.nan)}
    for k in ("reliability", "lower", "upper"):
        out[k] = np.full((stop - start, nt, m), np.nan)
    for i, r in enumerate(res):
        n = r["crossing"].size
        out["times"][i] = r["times"]
        out["crossing"][i, :n] = r["crossing"]
        for k in ("reliability", "lower", "upper"):
            out[k][i, :n] = r[k]
    return out


def robot_forecast(robot: RobotData, *, r_min: float | None = None, within_h: float = 1000.0, n_times: int = 41,
                   confidence: float = 0.95) -> RobotForecast | None:
    """R(t) with its band for one robot's targets (None when the robot has no forecast: see its status notes)."""
    job = _forecast_job(robot, _settings(0.2, within_h, r_min, confidence), int(n_times))
    if job is None:
        return None
    r = _forecast_one(job)
    return RobotForecast(robot.serial, r["times"], tuple(n for n, _ in job["targets"]), r["reliability"], r["lower"],
                         r["upper"], r["crossing"], job["r_min"], confidence)


def fleet_forecast(engine_or_data, *, serials: Sequence[str] | None = None, r_min: float | None = None,
                   within_h: float = 1000.0, n_times: int = 41, confidence: float = 0.95,
                   execution=None) -> tuple[list[RobotForecast], list[str]]:
    """R(t) forecasts of many robots, on a Dask cluster when ``execution`` asks for one.

    Parameters
    ----------
    engine_or_data : Engine or FleetData
    serials : sequence of str, optional
    r_min, within_h, n_times, confidence
        As :func:`fleet_status`; ``n_times`` points from the epoch start to t_max.
    execution : kinrel.workspace.Execution, optional
        ``workers=N`` / ``scheduler=...`` run the robots in chunks on Dask
        (:func:`kinrel.workspace.run_chunks`); the result does not depend on where it ran.

    Returns
    -------
    (list of RobotForecast, list of str)
        The forecasts and the serials of robots without one.
    """
    from kinrel.workspace import Execution, run_chunks

    settings = _settings(0.2, within_h, r_min, confidence)
    data = engine_or_data if isinstance(engine_or_data, FleetData) else load_fleet(engine_or_data, serials)
    jobs, skipped = [], []
    for r in data.robots:
        j = _forecast_job(r, settings, int(n_times))
        (skipped.append(r.serial) if j is None else jobs.append(j))
    if not jobs:
        return [], skipped
    ex = (execution or Execution()).with_chunk_size(max(1, min(50, len(jobs))))
    spec = {"what": "fleet-forecast", "robots": [j["serial"] for j in jobs],
            "hash": hashlib.sha256(repr([(j["serial"], j["model"].level, j["model"].gain, j["model"].start, j["t_max"])
                                         for j in jobs]).encode()).hexdigest(), "n_times": int(n_times)}
    run = run_chunks(_forecast_chunk, jobs, len(jobs), spec=spec, execution=ex, label="fleet-forecast")
    out = []
    for (a, b), res in zip([(i, min(i + ex.chunk_size, len(jobs))) for i in range(0, len(jobs), ex.chunk_size)], run.results):
        for k, j in enumerate(jobs[a:b]):
            n = len(j["targets"])
            out.append(RobotForecast(j["serial"], res["times"][k], tuple(t for t, _ in j["targets"]),
                                     res["reliability"][k, :n], res["lower"][k, :n], res["upper"][k, :n],
                                     res["crossing"][k, :n], j["r_min"], confidence))
    return out, skipped
