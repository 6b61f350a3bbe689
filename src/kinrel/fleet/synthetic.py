"""A synthetic fleet (SYNTHETIC data, not measured): robots, weekly accuracy checks, calibrations, failures.

Every robot ``i`` (serial ``SYN-0000``, ...; seeded, :func:`synthetic_fleet`):

* runs ``hours_per_week_i ~ U(40, 120)`` operating hours a week (each week ±10 %) from its commissioning date
  (spread over the first year) for ``years`` years, checked once a week;
* degrades as the model of :mod:`kinrel.lifetime.degradation` with proportional growth: the
  true multiplier ``m(t) = m_c + beta_i (Phi(t) - Phi(c))`` (``Phi`` the Weibull CDF of
  ``shape``, ``scale``), ``beta_i ~ U(0.2, 1.0)``, measured as ``trace_mm2 = y0_i m(t) (1 + e)``
  with ``y0_i = 0.015 mm² · LogNormal(0, 0.1)`` and ``e ~ N(0, noise²)``;
* is calibrated when the true ``m`` has grown by ``calibrate_at`` (25 %) since the last
  calibration, which sets ``m <- gamma m`` (reset "total");
* fails as a power-law NHPP (Crow-AMSAA) with ``beta_f ~ U(1.0, 1.6)`` and about
  ``failures_per_year`` failures in its first year (:func:`kinrel.lifetime.simulate_power_law`),
  40 % of them accuracy-related.

One ``numpy.random.default_rng(seed)`` draws everything in a fixed order: the same seed gives
the same fleet. :func:`write_synthetic_fleet` writes the CSV files ``kinrel fleet import-checks``
and ``import-failures`` read, plus ``robots.csv`` and ``calibrations.csv``.
"""
from __future__ import annotations

import csv
import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinrel._core.validation import KinrelError, check_positive
from kinrel.lifetime import simulate_power_law, weibull_phi

__all__ = ["SyntheticFleet", "synthetic_fleet", "write_synthetic_fleet", "load_synthetic_fleet"]

_COMPONENTS = ("J2 encoder drift", "wrist bearing wear", "servo amplifier alarm", "gripper valve", "J3 reducer backlash",
               "controller fan", "cable harness")
_ACCURACY = {"J2 encoder drift", "wrist bearing wear", "J3 reducer backlash"}


@dataclass(frozen=True, eq=False)
class SyntheticFleet:
    """Rows of a synthetic fleet (lists of dicts, ready for CSV) and the truth they came from."""

    robots: list
    checks: list
    calibrations: list
    failures: list
    truth: list
    seed: int


def synthetic_fleet(n_robots: int = 1000, *, years: float = 5.0, seed: int = 0, shape: float = 1.18,
                    scale: float = 9200.0, gamma: float = 0.85, calibrate_at: float = 0.25, noise: float = 0.01,
                    failures_per_year: float = 4.0, start: str = "2021-01-04", prefix: str = "SYN") -> SyntheticFleet:
    """Generate a fleet (see the module docstring); everything seeded by ``seed``."""
    n = int(check_positive(n_robots, "n_robots"))
    years = check_positive(years, "years")
    rng = np.random.default_rng(seed)
    t0 = _dt.datetime.fromisoformat(start)
    weeks = int(round(years * 52))
    robots, checks, cals, fails, truth = [], [], [], [], []
    for i in range(n):
        serial = f"{prefix}-{i:04d}"
        hpw = float(rng.uniform(40, 120))
        beta = float(rng.uniform(0.2, 1.0))
        y0 = 0.015 * float(rng.lognormal(0.0, 0.1))
        com = t0 + _dt.timedelta(days=int(rng.integers(0, 365)))
        robots.append({"serial": serial, "cell": f"cell-{i // 10:03d}", "commissioned": com.strftime("%Y-%m-%d")})
        m_c, c = 1.0, 0.0
        my_cals = []
        h = 0.0
        for w in range(1, weeks + 1):
            h = round(h + hpw * float(rng.uniform(0.9, 1.1)), 1)
            m = m_c + beta * float(weibull_phi(h, shape, scale) - weibull_phi(c, shape, scale))
            if m >= m_c * (1 + calibrate_at) and m_c > 0:
                # calibrate just before this check; the check sees the reset state
                c = round(h - 0.05, 2)
                m_c = gamma * m
                when = com + _dt.timedelta(weeks=w, hours=-1)
                my_cals.append({"serial": serial, "hours": c, "date": when.strftime("%Y-%m-%dT%H:%M:%S")})
                m = m_c
            val = y0 * m * (1 + noise * float(rng.standard_normal()))
            checks.append({"serial": serial, "time": (com + _dt.timedelta(weeks=w)).strftime("%Y-%m-%dT%H:%M:%S"),
                           "hours": h, "trace_mm2": f"{val:.7g}"})
        end = checks[-1]["hours"]
        cals.extend(my_cals)
        bf = float(rng.uniform(1.0, 1.6))
        lam = failures_per_year / (52 * hpw) ** bf
        ft = simulate_power_law(lam, bf, end, seed=int(rng.integers(2**31)))
        for t in ft:
            comp = _COMPONENTS[int(rng.integers(len(_COMPONENTS)))]
            d = com + _dt.timedelta(weeks=float(t) / hpw)
            fails.append({"serial": serial, "date": d.strftime("%Y-%m-%dT%H:%M:%S"), "hours": round(float(t), 1),
                          "component": comp, "accuracy": "yes" if comp in _ACCURACY else "no"})
        truth.append({"serial": serial, "hours_per_week": hpw, "gain": beta, "y0": y0, "failure_beta": bf, "failure_lam": lam})
    return SyntheticFleet(robots, checks, cals, fails, truth, int(seed))


def _write(path: Path, rows: list, cols: list, header: str) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(header)
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def write_synthetic_fleet(fleet: SyntheticFleet, folder) -> dict:
    """Write robots.csv, checks.csv, calibrations.csv and failures.csv into ``folder``; their paths."""
    out = Path(folder)
    if not out.is_dir():
        raise KinrelError(f"folder: expected an existing folder, got {str(out)!r}")
    head = f"# SYNTHETIC fleet data (not measured): kinrel.fleet.synthetic_fleet(seed={fleet.seed}); see docs/fleet.md\n"
    paths = {k: out / f"{k}.csv" for k in ("robots", "checks", "calibrations", "failures")}
    _write(paths["robots"], fleet.robots, ["serial", "cell", "commissioned"], head)
    _write(paths["checks"], fleet.checks, ["serial", "time", "hours", "trace_mm2"], head)
    _write(paths["calibrations"], fleet.calibrations, ["serial", "hours", "date"], head)
    _write(paths["failures"], fleet.failures, ["serial", "date", "hours", "component", "accuracy"], head)
    return {k: str(v) for k, v in paths.items()}


def load_synthetic_fleet(engine, fleet: SyntheticFleet, *, study, folder) -> dict:
    """Add the robots (all with ``study``), calibrations, and import the checks and failures files."""
    from kinrel.fleet.store import add_calibration, add_robot, import_checks, import_failures

    paths = write_synthetic_fleet(fleet, folder)
    for r in fleet.robots:
        add_robot(engine, serial=r["serial"], commissioned=r["commissioned"], study=study, cell=r["cell"])
    for c in fleet.calibrations:
        add_calibration(engine, c["serial"], hours=c["hours"], date=c["date"], reset="total")
    a = import_checks(engine, paths["checks"])
    b = import_failures(engine, paths["failures"])
    return {"checks": a.added, "failures": b.added, "calibrations": len(fleet.calibrations), "robots": len(fleet.robots)}
