"""Fleet computations against independent references.

* the alerts and crossings of ``fleet status`` against ``kinrel forecast`` run on one robot's
  checks alone (a study file with ``accuracy_checks``), and against
  :class:`~kinrel.lifetime.CovarianceDegradation` with a calibration reset;
* Nelson's MCF against a hand-computed example, the equal-follow-up closed form and a plain
  loop over systems;
* the shared-intensity test against a numerical maximisation of the pooled likelihood
  (scipy.optimize), :func:`kinrel.lifetime.fit_power_law`, and its size under H0 by Monte Carlo.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kinrel._core.validation import KinrelError
from kinrel.lifetime import CovarianceDegradation, first_crossing, simulate_accuracy_checks, weibull_phi
from test_fleet_store import STUDY, db_url, write  # noqa: F401  (db_url: the both-backends fixture)


def _checks_csv(path, hours, values, serial=None, t0="2023-01-02"):
    import datetime as dt

    d0 = dt.datetime.fromisoformat(t0)
    head = ("serial," if serial else "") + "time,hours,trace_mm2\n"
    rows = "".join((f"{serial}," if serial else "") + f"{(d0 + dt.timedelta(days=7 * (i + 1))).isoformat()},{float(h)!r},{float(v)!r}\n"
                   for i, (h, v) in enumerate(zip(hours, values)))
    return write(path, head + rows)


def _fleet(db, robots):
    """robots: list of (serial, checks csv path, calibrations [(hours, date)])."""
    from kinrel.fleet.store import add_calibration, add_robot, import_checks, init_db, open_db

    init_db(db)
    eng = open_db(db)
    for serial, path, cals in robots:
        add_robot(eng, serial=serial, commissioned="2023-01-01", study=STUDY)
        for h, d in cals:
            add_calibration(eng, serial, hours=h, date=d)
        import_checks(eng, path, serial=serial)
    return eng


# ----------------------------------------------------------------------------- against kinrel forecast
def test_status_agrees_with_kinrel_forecast_on_one_robots_checks(tmp_path, capsys):
    from kinrel.cli import main
    from kinrel.fleet.compute import fleet_forecast, fleet_status

    hours = np.arange(1, 61) * 80.0
    y = simulate_accuracy_checks(hours, baseline=0.015, gain=0.6, shape=1.18, scale=9200.0, noise_sd=1.5e-4, seed=11)
    csv = _checks_csv(tmp_path / "checks.csv", hours, np.round(y, 8))
    study = tmp_path / "one_robot.toml"
    study.write_text(STUDY.read_text().replace("[degradation]\n", '[degradation]\naccuracy_checks = "checks.csv"\n'))
    assert main(["forecast", str(study), "--json"]) == 0
    ref = json.loads(capsys.readouterr().out)
    kf = {t["target"]: t for t in ref["targets"]}
    eng = _fleet(f"sqlite:///{tmp_path / 'f.db'}", [("R1", csv, [])])
    within = 2500.0
    st = fleet_status(eng, within_h=within).robot("R1")
    assert st.fit["gain"] == pytest.approx(ref["degradation"]["gain"], rel=1e-12)
    assert st.fit["gain_se"] == pytest.approx(ref["degradation"]["gain_se"], rel=1e-12)
    last = hours[-1]
    n_alert = 0
    for t in st.targets:
        want = kf[t.name]["time_below_r_min_h"]
        if want is None:
            assert t.crossing_h is None, t.name
        else:
            assert t.crossing_h == pytest.approx(want, rel=1e-6), t.name
        alerted = any(a.target == t.name and a.kind in ("forecast", "below") for a in st.alerts)
        assert alerted == (want is not None and want <= last + within), t.name
        n_alert += alerted
    assert 0 < n_alert < len(st.targets)  # the case separates alerting and quiet targets
    # the curves and band of `fleet forecast` are those of `kinrel forecast` (same grid: 0 .. horizon)
    (fc,), _ = fleet_forecast(eng, within_h=within, n_times=41)
    for j, name in enumerate(fc.targets):
        np.testing.assert_allclose(fc.times, kf[name]["times_h"], rtol=1e-12)
        np.testing.assert_allclose(fc.reliability[j], kf[name]["reliability"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fc.lower[j], kf[name]["lower"], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(fc.upper[j], kf[name]["upper"], rtol=1e-7, atol=1e-9)
        want = kf[name]["time_below_r_min_h"]
        assert (math.isnan(fc.crossing_h[j]) if want is None else fc.crossing_h[j] == pytest.approx(want, rel=1e-8))


def test_after_a_calibration_the_fit_restarts_and_matches_the_reset_model(tmp_path):
    """Noise-free checks of Σq(t) with a 'total' reset (γ = 0.85) at 3000 h: the fleet's epoch model
    is CovarianceDegradation with that calibration, and its crossing the same."""
    from kinrel.fleet.compute import _setup as setup_of
    from kinrel.fleet.compute import fleet_status
    from kinrel.study.forecast import target_reliability

    k, eta, beta, y0, c, gamma = 1.18, 9200.0, 0.9, 0.015, 3000.0, 0.85
    model = CovarianceDegradation(np.eye(2), beta, k, eta, gamma=gamma, reset="total")
    hours = np.arange(1, 81) * 75.0
    m = model.sigma(hours, [c])[:, 0, 0]  # the multiplier of Σq(0)
    eng = _fleet(f"sqlite:///{tmp_path / 'f.db'}", [("R1", _checks_csv(tmp_path / "c.csv", hours, y0 * m), [(c, "2023-10-01")])])
    st = fleet_status(eng, growth_limit=0.05, within_h=1e5).robot("R1")
    m_c = gamma * (1 + beta * weibull_phi(c, k, eta))
    assert st.epoch_start_h == c and st.n_epoch_checks == int((hours >= c).sum())
    assert st.fit["gain"] == pytest.approx(beta, rel=1e-9)
    assert st.fit["level"] == pytest.approx(m_c, rel=1e-9)
    assert st.growth == pytest.approx(m[-1] / m_c - 1, rel=1e-9)
    assert any(a.kind == "growth" for a in st.alerts)
    s = setup_of(STUDY.read_text(), str(STUDY.resolve()))
    real = CovarianceDegradation(s.sigma0, beta, k, eta, gamma=gamma, reset="total")
    for t in st.targets:
        rel = target_reliability(s.study, s.study.target(t.name).q, t.name)
        want = first_crossing(real, rel, st.r_min, t_start=c, t_max=st.t_max, calibrations=[c], vectorized=True)
        assert (t.crossing_h is None) == (want is None)
        if want is not None:
            assert t.crossing_h == pytest.approx(want, rel=1e-6)
        assert t.r_now == pytest.approx(float(rel(real.sigma(hours[-1], [c])[None])[0]), rel=1e-9)
    quiet = fleet_status(eng, growth_limit=10.0, within_h=1.0).robot("R1")
    assert not any(a.kind == "growth" for a in quiet.alerts)


def test_too_few_checks_and_no_study_are_notes_not_errors(tmp_path):
    from kinrel.fleet.compute import fleet_status
    from kinrel.fleet.store import add_robot, import_checks, init_db, open_db

    init_db(str(tmp_path / "f.db"))
    eng = open_db(str(tmp_path / "f.db"))
    add_robot(eng, serial="M1", commissioned="2023-01-01", model="fanuc_lrmate200id7l")
    add_robot(eng, serial="S1", commissioned="2023-01-01", study=STUDY)
    import_checks(eng, _checks_csv(tmp_path / "c.csv", [100.0, 200.0], [0.015, 0.02], serial="S1"))
    st = fleet_status(eng)
    s1, m1 = st.robot("S1"), st.robot("M1")
    assert s1.fit is None and "needs 3" in " ".join(s1.notes) and s1.growth == pytest.approx(0.02 / 0.015 - 1)
    assert "no study file" in " ".join(m1.notes) and m1.targets == ()
    assert st.robots[0].serial == "S1"  # its growth alert puts it first


# ----------------------------------------------------------------------------- MCF
def test_mcf_hand_computed_example():
    """Systems A: 2, 5 (end 8); B: 3 (end 6); C: 4, 7 (end 10): by hand, M(7) = 4/3 + 1/2 and
    Var M(7) = [(-1/36)^2 + (-1/9)^2 + (5/36)^2] = 7/216, Var M(5) = 2/27."""
    from kinrel.fleet.intensity import mean_cumulative_function

    m = mean_cumulative_function([[2, 5], [3], [4, 7]], [8, 6, 10])
    np.testing.assert_allclose(m.times, [2, 3, 4, 5, 7])
    np.testing.assert_allclose(m.mcf, [1 / 3, 2 / 3, 1, 4 / 3, 11 / 6], rtol=1e-14)
    np.testing.assert_array_equal(m.at_risk, [3, 3, 3, 3, 2])
    assert m.variance[3] == pytest.approx(2 / 27, rel=1e-13)
    assert m.variance[4] == pytest.approx(7 / 216, rel=1e-13)
    z = 1.959963984540054
    assert m.upper[4] == pytest.approx(11 / 6 + z * math.sqrt(7 / 216), rel=1e-12)
    assert m(6.5) == pytest.approx(4 / 3) and m(1.0) == 0.0


def test_mcf_with_equal_follow_up_is_the_mean_count_and_its_variance():
    """All systems observed to T: M(t) = mean count, Var = sum (n_i - mean)^2 / k^2 (closed form)."""
    from kinrel.fleet.intensity import mean_cumulative_function

    rng = np.random.default_rng(3)
    k = 12
    sys_ = [np.sort(rng.uniform(0, 100, rng.poisson(6))) for _ in range(k)]
    m = mean_cumulative_function(sys_, np.full(k, 100.0))
    for t in (10.0, 55.0, 99.0):
        n = np.array([(s <= t).sum() for s in sys_])
        j = np.searchsorted(m.times, t, side="right") - 1
        assert m.mcf[j] == pytest.approx(n.mean(), rel=1e-12)
        assert m.variance[j] == pytest.approx(((n - n.mean()) ** 2).sum() / k**2, rel=1e-10)


def test_mcf_against_a_plain_loop_with_staggered_ends():
    from kinrel.fleet.intensity import mean_cumulative_function

    rng = np.random.default_rng(5)
    ends = rng.uniform(30, 100, 9)
    sys_ = [np.sort(rng.uniform(0, e, rng.poisson(5))) for e in ends]
    m = mean_cumulative_function(sys_, ends)
    for j, u in enumerate(m.times):
        total, inner = 0.0, np.zeros(len(sys_))
        for v in m.times[: j + 1]:
            r = sum(1 for e in ends if e >= v)
            d = sum(int((s == v).sum()) for s in sys_)
            total += d / r
            for i, (s, e) in enumerate(zip(sys_, ends)):
                if e >= v:
                    inner[i] += (int((s == v).sum()) - d / r) / r
        assert m.mcf[j] == pytest.approx(total, rel=1e-12)
        assert m.variance[j] == pytest.approx((inner**2).sum(), rel=1e-10, abs=1e-15)


def test_mcf_rejects_bad_input():
    from kinrel.fleet.intensity import mean_cumulative_function

    with pytest.raises(KinrelError, match="end_times"):
        mean_cumulative_function([[1.0]], [1.0, 2.0])
    with pytest.raises(KinrelError, match=r"failure_times\[0\]"):
        mean_cumulative_function([[5.0]], [4.0])


# ----------------------------------------------------------------------------- shared intensity
def _negll(params, sys_, ends):
    lam, beta = np.exp(params)
    ll = 0.0
    for s, e in zip(sys_, ends):
        ll += s.size * math.log(lam * beta) + (beta - 1) * np.log(s).sum() - lam * e**beta
    return -ll


def test_shared_intensity_fits_against_numerical_maximisation_and_fit_power_law():
    from scipy import optimize

    from kinrel.fleet.intensity import shared_intensity_test
    from kinrel.lifetime import fit_power_law, simulate_power_law

    ends = np.array([900.0, 1200.0, 1500.0, 700.0])
    sys_ = [simulate_power_law(0.02, b, e, seed=i) for i, (b, e) in enumerate(zip([1.1, 1.3, 1.2, 1.4], ends))]
    res = shared_intensity_test(sys_, ends)
    opt = optimize.minimize(_negll, x0=[math.log(0.01), 0.0], args=(sys_, ends), method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
    assert res.beta == pytest.approx(math.exp(opt.x[1]), rel=1e-5)
    assert res.lam == pytest.approx(math.exp(opt.x[0]), rel=1e-4)
    assert res.loglik_common == pytest.approx(-opt.fun, abs=1e-7)
    for i, (s, e) in enumerate(zip(sys_, ends)):
        f = fit_power_law(s, end_time=e)
        assert res.beta_i[i] == pytest.approx(f.beta, rel=1e-12)
        assert res.lam_i[i] == pytest.approx(f.lam, rel=1e-12)
    assert res.df == 6


def test_shared_intensity_size_and_power_by_monte_carlo():
    """Under H0 the rejection rate at 5 % lies in the 99.9 % binomial band of 400 fleets; with
    two very different shapes the test rejects."""
    from scipy.stats import binom

    from kinrel.fleet.intensity import shared_intensity_test
    from kinrel.lifetime import simulate_power_law

    n_rep, ends = 400, np.array([1000.0, 800.0, 1200.0, 1000.0])
    rej = 0
    for r in range(n_rep):
        sys_ = [simulate_power_law(30 / 1000**1.3, 1.3, e, seed=10_000 + 4 * r + i) for i, e in enumerate(ends)]
        rej += shared_intensity_test(sys_, ends).p_value < 0.05
    lo, hi = binom.ppf([0.0005, 0.9995], n_rep, 0.05)
    assert lo <= rej <= hi, rej
    sys_ = [simulate_power_law(30 / 1000**b, b, 1000.0, seed=i) for i, b in enumerate([0.7, 0.7, 2.5, 2.5])]
    assert shared_intensity_test(sys_, np.full(4, 1000.0)).p_value < 1e-3


# ----------------------------------------------------------------------------- synthetic fleet, Dask
def test_synthetic_fleet_is_seeded():
    from kinrel.fleet.synthetic import synthetic_fleet

    a, b, c = synthetic_fleet(3, years=1, seed=4), synthetic_fleet(3, years=1, seed=4), synthetic_fleet(3, years=1, seed=5)
    assert a.checks == b.checks and a.failures == b.failures and a.calibrations == b.calibrations
    assert a.checks != c.checks
    for s in ("SYN-0000", "SYN-0001", "SYN-0002"):
        h = [r["hours"] for r in a.checks if r["serial"] == s]
        assert len(h) == 52 and np.all(np.diff(h) > 0)


@pytest.mark.slow
def test_fleet_forecast_on_dask_equals_the_local_run(tmp_path):
    from kinrel.fleet.compute import fleet_forecast
    from kinrel.fleet.store import init_db, open_db
    from kinrel.fleet.synthetic import load_synthetic_fleet, synthetic_fleet
    from kinrel.workspace import Execution

    init_db(str(tmp_path / "f.db"))
    eng = open_db(str(tmp_path / "f.db"))
    load_synthetic_fleet(eng, synthetic_fleet(4, years=1, seed=8), study=STUDY, folder=tmp_path)
    local, _ = fleet_forecast(eng, n_times=11)
    dist, _ = fleet_forecast(eng, n_times=11, execution=Execution(workers=2, chunk_size=2))
    assert [f.serial for f in local] == [f.serial for f in dist] and len(local) == 4
    for a, b in zip(local, dist):
        np.testing.assert_array_equal(a.reliability, b.reliability)
        np.testing.assert_array_equal(a.crossing_h, b.crossing_h)
