"""Notebook display of results (kinrel._core.display): short repr, escaped HTML, pandas tables, progress.

Every public result class is built from a real, small run (the example studies, tiny grids,
hand-computed ISO 9283 data, synthetic lifetime data). Its ``repr`` must be one short line and
never contain an array's contents; its ``_repr_html_`` must parse as balanced HTML with every
user string escaped. ``to_dataframe`` is checked against the result's own arrays with the
documented unit conversion written out here (x 1000 for mm, x 180/pi for degrees), and against
hand-computed values where the test has them (ISO 9283).
"""
import html.parser
import io
import math
import pathlib
import sys

import numpy as np
import pytest

from kinrel._core import display
from kinrel._core.validation import KinrelError
from test_iso9283 import HAND_CMD, HAND_CSV  # the hand-computed ISO 9283 example

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DEG = math.pi / 180
MM_PER_M = 1000.0
DEG_PER_RAD = 180.0 / math.pi
MAX_REPR = 300

# ============================================================================ building real results
@pytest.fixture(scope="module")
def results(study):
    """Every public result class, each from a small real run: name -> object."""
    from kinrel import estimate
    from kinrel.geometry import ik, singularity_distances
    from kinrel.geometry.rotations import make_transform, wpr_to_matrix
    from kinrel.reliability import Problem
    from kinrel.reliability.analytic import probability_batch
    from kinrel.uncertainty import propagate
    from kinrel.workspace import maps, paths, redundancy, selection
    from kinrel.workspace import trajectory as tj

    out = {}
    em, dom = study.errors, study.tolerance
    q = study.target("medium").q
    prob = Problem(em, q, dom, "medium")
    out["Problem"] = prob
    out["Study"], out["Target"], out["RobotModel"], out["ErrorModel"] = study, study.targets[0], em.model, em
    out["ReliabilityResult"] = estimate(prob, "mc", samples=4000, seed=1)
    out["ReliabilityResult_analytic"] = estimate(prob, "analytic")
    from kinrel.reliability.analytic.gaussian import probability
    d = propagate(em, q)
    out["PoseDistribution"] = d
    out["AnalyticResult"] = probability(dom, d.mean, d.cov)
    db = propagate(em, np.array([q, study.target("compact").q]))
    out["BatchResult"] = probability_batch(dom, db.mean, db.cov)
    T = prob.nominal_pose
    out["IKSolutions"] = ik(em.model, T)
    out["SingularityDistances"] = singularity_distances(em.model, np.array([q, q]))
    out["ReliabilityMap"] = maps.joint_map(em, dom, q, (2, 3), ((-40 * DEG, 40 * DEG), (-30 * DEG, 30 * DEG)), (3, 4))
    R = wpr_to_matrix([math.pi, 0, 0])
    out["ReliabilityMap_plane"] = maps.plane_map(em, dom, R, [0.0, 0.0, 0.25], ranges=((-0.9, 0.9), (-0.9, 0.9)),
                                                 sizes=(4, 3))
    W = np.array([make_transform(R, [0.55, -0.1, 0.25]), make_transform(wpr_to_matrix([math.pi, 0, 30 * DEG]),
                                                                        [0.7, 0.1, 0.3])])
    P = paths.make_path(W, points=5)
    traj = tj.trajectory_reliability(em, dom, P, r_min=0.99, operation=True, draws=200, seed=0)
    out["TrajectoryResult"] = traj
    out["BranchPath"] = traj.path
    out["OperationReliability"] = traj.operation
    out["BranchRanking"] = selection.rank_branches(em, dom, T)
    out["BranchReliability"] = out["BranchRanking"][0]
    out["FreeAxisChoice"] = selection.free_axis_search(em, dom, T[None], angles=8, refine=False)
    out["FixturePlacement"] = selection.place_fixture(em, dom, [make_transform(R, [0.0, 0.0, 0.0])],
                                                      origin=[0.5, 0.0, 0.2], grid=(2, 2, 2), refine=False, starts=1)
    from kinrel.geometry.robots import get_robot
    from kinrel.uncertainty import ErrorModel
    panda = get_robot("franka_panda")
    qp = panda.configuration(next(iter(panda.configurations)))
    from kinrel.geometry.kinematics import fk
    Tp = fk(panda, qp)
    emp = ErrorModel.from_spec(panda, sigma={"theta_1": 0.01 * DEG, "theta_2": 0.01 * DEG})
    out["SelfMotion"] = redundancy.self_motion(panda, Tp, qp, step=0.2, max_points=40)
    search = redundancy.optimise_redundancy(emp, dom, Tp, q_default=qp, max_points=40)
    out["RedundancySearch"] = search
    out["RedundancyOptimum"] = search.best
    from kinrel.workspace.execution import Execution, run_chunks
    out["ChunkRun"] = run_chunks(_chunk, 2.0, 3, spec={"test": "display"}, execution=Execution(chunk_size=1))

    # ------------------------------------------------------------------ measurement
    from kinrel.measurement import (
        calibrate,
        calibrate_robot,
        compare_model,
        compare_to_model,
        cross_validate_robot_error_model,
        fit_robot_error_model,
        iso9283,
        read_commanded,
        read_measurements,
        register_frame,
    )
    meas = read_measurements(io.StringIO(HAND_CSV.replace("P2", "<script>P2</script>")))
    cmd = read_commanded(io.StringIO(HAND_CMD.replace("P2", "<script>P2</script>")))
    rep = iso9283(meas, cmd)
    out["MeasurementSet"] = meas
    out["PoseMeasurements"] = meas.poses[0]
    out["CommandedPose"] = next(iter(cmd.values()))
    out["ISO9283Report"] = rep
    out["ISO9283Pose"] = rep.poses[0]
    out["PoseRepeatability"] = rep.poses[0].repeatability
    out["PoseAccuracy"] = rep.poses[0].accuracy
    rng = np.random.default_rng(3)
    model = em.model
    Q = np.array([study.target(n).q for n in ("compact", "medium", "extended")])
    samples = [rng.multivariate_normal(fk(model, qq)[:3, 3], propagate(em, qq).position_cov + 1e-12 * np.eye(3), 40)
               for qq in Q]
    nominal = fk(model, Q)[:, :3, 3]
    out["Registration"] = register_frame([s.mean(axis=0) for s in samples], nominal)
    mc = compare_model(samples[0], propagate(em, Q[0]).position_cov)
    out["ModelComparison"] = mc
    out["PrincipalComparison"] = mc.principal[0]
    out["NormalityTests"] = mc.normality
    out["CovarianceTest"] = mc.covariance_test
    rmc = compare_to_model(em, Q, samples, frame="unregistered", noise_cov=np.eye(3) * 1e-12)
    out["RobotModelComparison"] = rmc
    out["ConfigurationComparison"] = rmc.configurations[0]
    out["EigenvalueTest"] = rmc.configurations[0].eigen_test
    names = [n for n in em.names if em.std[em.names.index(n)] > 0][:3]
    fit = fit_robot_error_model(model, Q, samples, parameters=names, noise_cov=np.eye(3) * 1e-12)
    out["RobotErrorFit"] = fit
    out["ErrorModelFit"] = fit.fit
    out["CrossValidation"] = cross_validate_robot_error_model(model, Q, samples, parameters=names,
                                                              noise_cov=np.eye(3) * 1e-12)
    true = model.with_parameters({"a_2": 0.3e-3, "theta_2": 0.02 * DEG})
    Qc = model.from_mechanical(rng.uniform(model.limits[:, 0] * 0.6, model.limits[:, 1] * 0.6, (12, model.n)))
    Pc = fk(true, Qc, limits="ignore")[:, :3, 3] + 1e-5 * rng.standard_normal((12, 3))
    cal = calibrate_robot(model, Qc, Pc, parameters=["a_2", "theta_2"])
    from kinrel.measurement import JointPoseData
    out["JointPoseData"] = JointPoseData(Qc, Pc, None, tuple(f"r{k}" for k in range(12)), tuple(range(2, 14)), "<array>")
    out["RobotCalibration"] = cal
    out["CalibrationResult"] = cal.result
    out["CalibrationResult_generic"] = calibrate(lambda p: np.array([[p[0] + p[1], p[0] - p[1], 2 * p[0]]]),
                                                 np.array([[1.0, 0.0, 1.0]]), np.zeros(2), names=["p", "<q>"])

    # ------------------------------------------------------------------ lifetime
    from kinrel.lifetime import (
        CovarianceDegradation,
        DegradationPreset,
        compare_degradation_models,
        cramer_von_mises,
        fit_degradation,
        fit_power_law,
        fit_weibull,
        forecast_reliability,
        horizon_validation,
        laplace_test,
        nhpp_plot_data,
        probability_plot_data,
        read_accuracy_checks,
        read_failure_log,
        recalibration_schedule,
        recommend_model,
    )
    log = read_failure_log(EXAMPLES / "failure_log_synthetic.csv")
    out["FailureLog"] = log
    pl = fit_power_law(log)
    out["PowerLawFit"] = pl
    out["TrendTest"] = laplace_test(log.failure_hours, log.end_hours)
    out["CramerVonMises"] = cramer_von_mises(log.failure_hours, log.end_hours, n_sim=50, seed=0)
    out["NHPPPlotData"] = nhpp_plot_data(log.failure_hours, pl, n_bins=5)
    out["ModelAdvice"] = recommend_model(log)
    lives = np.array([120.0, 340.0, 560.0, 800.0, 1100.0, 1500.0, 900.0])
    cens = np.array([False, False, False, False, False, False, True])
    out["WeibullFit"] = fit_weibull(lives, cens)
    out["ProbabilityPlotData"] = probability_plot_data(lives, cens)
    ch = read_accuracy_checks(EXAMPLES / "accuracy_checks_synthetic.csv")
    out["AccuracyChecks"] = ch
    out["RegressionFit"] = fit_degradation(ch.hours, ch.values, shape=1.2, scale=9000.0)
    out["WienerFit"] = fit_degradation(ch.hours, ch.values, model="wiener")
    out["DegradationModelComparison"] = compare_degradation_models(ch.hours, ch.values, shape=1.2, scale=9000.0)
    hv = horizon_validation(ch.hours, ch.values, [(ch.hours[len(ch.hours) // 2], ch.hours[-1])], shape=1.2, scale=9000.0)
    out["HorizonValidation"] = hv
    out["HorizonRow"] = hv.rows[0]
    out["DegradationPreset"] = DegradationPreset(1.2, 9000.0, 0.3, 0.05, 1.0, "test")
    deg = CovarianceDegradation(np.diag([1e-6, 4e-6]), 0.5, 1.2, 9000.0, gamma=0.5, reset="excess")
    out["CovarianceDegradation"] = deg

    def rel(S):  # R = P(|x| < 3 mm) for x ~ N(0, S[0, 0])
        return math.erf(3e-3 / math.sqrt(2 * S[0, 0]))
    out["CalibrationSchedule"] = recalibration_schedule(deg, rel, 0.99, horizon=40000.0)
    out["ReliabilityForecast"] = forecast_reliability(deg, rel, np.linspace(0, 20000.0, 5), gain_se=0.05)

    # ------------------------------------------------------------------ study
    from kinrel.study.forecast import forecast_study
    fc = forecast_study(study, target="extended", n_times=4)
    out["StudyForecast"] = fc
    out["TargetForecast"] = fc.targets[0]
    out["DegradationSpec"] = fc.spec
    return out


def _chunk(job, start, stop):
    return {"x": job * np.arange(start, stop, dtype=float)}


#: Every public result class (and the study, robot and error model a notebook shows first), by the module
#: that defines it (each must be built in ``results``).
MODULES = {
    "kinrel.study.files": "Study Target", "kinrel.geometry.model": "RobotModel",
    "kinrel.uncertainty.errormodel": "ErrorModel",
    "kinrel.reliability.problem": "Problem ReliabilityResult",
    "kinrel.reliability.analytic.gaussian": "AnalyticResult BatchResult",
    "kinrel.uncertainty.propagation": "PoseDistribution",
    "kinrel.geometry.inverse": "IKSolutions",
    "kinrel.geometry.kinematics": "SingularityDistances",
    "kinrel.workspace.maps": "ReliabilityMap",
    "kinrel.workspace.trajectory": "TrajectoryResult OperationReliability",
    "kinrel.workspace.paths": "BranchPath",
    "kinrel.workspace.selection": "BranchReliability BranchRanking FreeAxisChoice FixturePlacement",
    "kinrel.workspace.redundancy": "SelfMotion RedundancyOptimum RedundancySearch",
    "kinrel.workspace.execution": "ChunkRun",
    "kinrel.measurement.io": "MeasurementSet PoseMeasurements CommandedPose JointPoseData",
    "kinrel.measurement.registration": "Registration",
    "kinrel.measurement.performance": "ISO9283Report ISO9283Pose PoseRepeatability PoseAccuracy",
    "kinrel.measurement.stattests": "NormalityTests CovarianceTest EigenvalueTest",
    "kinrel.measurement.comparison": "ModelComparison PrincipalComparison ConfigurationComparison RobotModelComparison",
    "kinrel.measurement.fitresults": "ErrorModelFit CrossValidation RobotErrorFit",
    "kinrel.measurement.calibration": "CalibrationResult RobotCalibration",
    "kinrel.lifetime.logs": "FailureLog",
    "kinrel.lifetime.weibull": "WeibullFit ProbabilityPlotData",
    "kinrel.lifetime.nhpp": "TrendTest PowerLawFit CramerVonMises NHPPPlotData",
    "kinrel.lifetime.advice": "ModelAdvice",
    "kinrel.lifetime.checks": "RegressionFit WienerFit DegradationModelComparison AccuracyChecks HorizonRow HorizonValidation",
    "kinrel.lifetime.degradation": "DegradationPreset CovarianceDegradation",
    "kinrel.lifetime.planning": "CalibrationSchedule ReliabilityForecast",
    "kinrel.study.forecast": "DegradationSpec TargetForecast StudyForecast",
}
CLASSES = {n: m for m, names in MODULES.items() for n in names.split()}


class _Checker(html.parser.HTMLParser):
    """Collects start/end tags, checks they nest, and gathers the text."""

    VOID = {"br", "hr", "img", "meta"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.tags, self.text, self.errors = [], [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parse_html(markup: str) -> _Checker:
    c = _Checker()
    c.feed(markup)
    c.close()
    assert not c.errors and not c.stack, (c.errors, c.stack, markup)
    return c


# ============================================================================ repr and HTML of every class
def test_every_class_is_covered(results):
    """Each public result class is built above and declares its summary (no dataclass repr left)."""
    import importlib
    built = {type(v).__name__ for v in results.values()}
    for name, module in CLASSES.items():
        cls = getattr(importlib.import_module(module), name)
        assert name in built, name
        assert cls.__repr__ is not object.__repr__ and "_repr_html_" in dir(cls), name
        if name != "BranchRanking":
            assert cls.__repr__ is display.summary_repr, name
    # and every class that declares a summary in src/ is in the list above (so it is tested here)
    declared = set()
    for path in (ROOT / "src" / "kinrel").rglob("*.py"):
        lines = path.read_text(encoding="utf-8").splitlines()
        for k, line in enumerate(lines):
            if line.startswith("@summary("):
                cls_line = next(x for x in lines[k + 1:] if x.startswith("class "))
                declared.add(cls_line.split()[1].split("(")[0].rstrip(":"))
    assert declared == set(CLASSES) - {"BranchRanking"}, declared ^ (set(CLASSES) - {"BranchRanking"})


@pytest.mark.parametrize("key", sorted(CLASSES) + ["ReliabilityResult_analytic", "ReliabilityMap_plane",
                                                    "CalibrationResult_generic"])
def test_repr_is_one_short_line_and_html_is_valid(results, key):
    obj = results[key]
    text = repr(obj)
    assert text.startswith(type(obj).__name__ + "(") and text.endswith(")"), text
    assert "\n" not in text and len(text) < MAX_REPR, (len(text), text)
    assert "array([" not in text and "...," not in text, text  # never an array's contents
    c = parse_html(obj._repr_html_())
    assert c.tags[0] == "table" and "td" in c.tags
    assert type(obj).__name__ in "".join(c.text)


def test_repr_headlines(results):
    """The headline numbers are the result's own, formatted as documented."""
    r = results["ReliabilityResult"]
    text = repr(r)
    lo, hi = r.ci
    assert "method='mc'" in text and f"n={r.samples:,}" in text and "95%" in text
    assert display.format_number(r.reliability, "prob") in text
    assert f"[{display.format_number(lo, 'prob')}, {display.format_number(hi, 'prob')}]" in text
    assert f"{r.elapsed_s * 1e3:.3g} ms" in text
    a = repr(results["ReliabilityResult_analytic"])
    assert "n=" not in a and "[" not in a  # no samples, no interval: left out, not "None"
    m = results["ReliabilityMap"]
    assert "grid=array(3x4)" in repr(m) and f"reachable={int(m.reachable.sum())}" in repr(m)
    p = results["PoseRepeatability"]
    assert "RP=3.232 mm" in repr(p)  # hand-computed: 1.5 + 3 sqrt(1/3) = 3.232051 mm
    w = results["WeibullFit"]
    assert f"shape={w.shape:.5g} [{w.shape_ci[0]:.5g}, {w.shape_ci[1]:.5g}] 95%" in repr(w)


def test_user_strings_are_escaped(results, study):
    from kinrel.reliability import Problem, ReliabilityResult
    evil = "<script>alert('x')</script>"
    r = ReliabilityResult(method="mc", reliability=0.5, ci=(0.4, 0.6), target=evil)
    for markup in (r._repr_html_(), Problem(study.errors, study.target("medium").q, study.tolerance, evil)._repr_html_(),
                   results["ISO9283Report"].poses[1]._repr_html_(), results["BranchRanking"]._repr_html_()):
        parse_html(markup)
        assert "<script" not in markup
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in r._repr_html_()
    assert "&lt;script&gt;P2&lt;/script&gt;" in results["ISO9283Report"].poses[1]._repr_html_()
    c = parse_html(r._repr_html_())
    assert evil in "".join(c.text)  # the text a browser shows is the user's string, verbatim


def test_format_helpers():
    f = display.format_number
    assert f(0.99712, "prob") == "0.99712" and f(0.9999987, "prob") == "0.99999870"  # 1 - R to 2-3 digits
    assert f(2.5e-7, "prob") == "2.500e-07" and f(1.0, "prob") == "1" and f(65536) == "65,536"
    assert f(np.int64(7)) == "7" and f(np.float64(0.123456789)) == "0.12346" and f(float("nan")) == "nan"
    v = display.format_value
    assert v(np.zeros((64, 64))) == "array(64x64)" and v(np.array([1.0, 2.5])) == "[1, 2.5]"
    assert v(np.arange(8.0)) == "array(8)" and v(tuple(range(9))) == "(9 items)" and v({"a": 1}) == "{1 keys}"
    assert v("x" * 100).endswith("…'") and len(v("x" * 100)) <= display.MAX_TEXT + 2
    assert v("a<b", quote=False) == "a<b"
    assert display.user_factor("mm") == pytest.approx(MM_PER_M) and display.user_factor("deg") == pytest.approx(DEG_PER_RAD)
    assert display.user_factor("ms") == pytest.approx(1e3)
    with pytest.raises(KinrelError, match="unit: expected one of"):
        display.user_factor("furlong")


# ============================================================================ to_dataframe
def test_joint_map_dataframe(results):
    m = results["ReliabilityMap"]
    df = m.to_dataframe()
    n0, n1 = m.shape
    assert len(df) == n0 * n1 == m.reliability.size
    a0, a1 = m.axis_names
    assert f"{a0}_deg" in df.columns and f"{a1}_deg" in df.columns and "q1_deg" in df.columns and "x_mm" in df.columns
    # C order: row i * n1 + j is cell (i, j)
    ii, jj = df["i"].to_numpy(), df["j"].to_numpy()
    np.testing.assert_array_equal(ii * n1 + jj, np.arange(n0 * n1))
    np.testing.assert_allclose(df[f"{a0}_deg"], np.asarray(m.axes[0])[ii] * DEG_PER_RAD, rtol=1e-15)
    np.testing.assert_allclose(df[f"{a1}_deg"], np.asarray(m.axes[1])[jj] * DEG_PER_RAD, rtol=1e-15)
    np.testing.assert_array_equal(df["reliability"], m.reliability[ii, jj])
    np.testing.assert_array_equal(df["half_width"], m.half_width[ii, jj])
    np.testing.assert_allclose(df["ci_low"], np.clip(m.reliability[ii, jj] - m.half_width[ii, jj], 0, 1))
    np.testing.assert_allclose(df["ci_high"], np.clip(m.reliability[ii, jj] + m.half_width[ii, jj], 0, 1))
    for k in range(m.q.shape[-1]):
        np.testing.assert_allclose(df[f"q{k + 1}_deg"], m.q[ii, jj, k] * DEG_PER_RAD, rtol=1e-15)
    for k, a in enumerate("xyz"):
        np.testing.assert_allclose(df[f"{a}_mm"], m.position[ii, jj, k] * MM_PER_M, rtol=1e-15)
    np.testing.assert_array_equal(df["reachable"], m.reachable[ii, jj])
    assert set(df["limiting"].dropna()) <= {"position", "orientation"}


def test_plane_map_dataframe_labels_and_unreachable(results):
    m = results["ReliabilityMap_plane"]
    df = m.to_dataframe()
    assert len(df) == m.reliability.size and {"u_mm", "v_mm"} <= set(df.columns)
    reach = m.reachable.ravel()
    assert reach.any() and not reach.all()
    assert df["branch"][reach].tolist() == [m.branch_labels[b] for b in m.branch.ravel()[reach]]
    assert df["branch"][~reach].isna().all() and df["limiting"][~reach].isna().all()
    assert df["reliability"][~reach].isna().all()  # NaN, never 0
    np.testing.assert_allclose(df["u_mm"], np.repeat(np.asarray(m.axes[0]), m.shape[1]) * MM_PER_M)


def test_trajectory_and_path_dataframes(results):
    from scipy.spatial.transform import Rotation
    t = results["TrajectoryResult"]
    df = t.to_dataframe()
    K = t.reliability.size
    assert len(df) == K and list(df["k"]) == list(range(K))
    for k, a in enumerate("xyz"):
        np.testing.assert_allclose(df[f"{a}_mm"], t.poses[:, k, 3] * MM_PER_M, rtol=1e-15)
    rv = Rotation.from_matrix(t.poses[:, :3, :3]).as_rotvec(degrees=True)  # scipy as the independent reference
    np.testing.assert_allclose(df[["rx_deg", "ry_deg", "rz_deg"]].to_numpy(), rv, atol=1e-9)
    np.testing.assert_array_equal(df["reliability"], t.reliability)
    np.testing.assert_array_equal(df["below_r_min"], t.below)
    np.testing.assert_allclose(df[[f"q{j + 1}_deg" for j in range(t.path.q.shape[1])]].to_numpy(),
                               t.path.q * DEG_PER_RAD, rtol=1e-15)
    assert df["branch"].tolist() == list(t.path.branch)
    p = results["BranchPath"].to_dataframe()
    assert len(p) == K and p["branch"].tolist() == list(t.path.branch)
    np.testing.assert_array_equal(p["reliability"], t.path.reliability)


def test_branch_ranking_is_a_list_with_a_table(results):
    rk = results["BranchRanking"]
    assert isinstance(rk, list) and len(rk) >= 2
    df = rk.to_dataframe()
    assert len(df) == len(rk) and list(df["rank"]) == list(range(1, len(rk) + 1))
    assert df["branch"].tolist() == [b.branch for b in rk]
    np.testing.assert_array_equal(df["reliability"], [b.reliability for b in rk])
    assert np.all(np.diff(df["reliability"].to_numpy()) <= 0)  # most reliable first
    np.testing.assert_allclose(df[[f"q{j + 1}_deg" for j in range(len(rk[0].q))]].to_numpy(),
                               np.array([b.q for b in rk]) * DEG_PER_RAD, rtol=1e-15)
    for name, factor in (("elbow", DEG_PER_RAD), ("wrist", DEG_PER_RAD), ("shoulder", MM_PER_M)):
        col = df[f"{name}_{'mm' if name == 'shoulder' else 'deg'}"].to_numpy()
        ref = np.array([np.nan if getattr(b, name) is None else getattr(b, name) * factor for b in rk])
        np.testing.assert_allclose(col, ref, rtol=1e-15)
    text = repr(rk)
    assert text.startswith("BranchRanking(") and "\n" not in text and len(text) < MAX_REPR
    assert repr(rk[0]).startswith("BranchReliability(branch=")


def test_ik_dataframe(results):
    s = results["IKSolutions"]
    df = s.to_dataframe()
    assert len(df) == len(s) and df["branch"].tolist() == list(s.branch)
    np.testing.assert_allclose(df["q2_deg"], s.q[:, 1] * DEG_PER_RAD, rtol=1e-15)
    np.testing.assert_allclose(df["position_residual_mm"], s.residual[:, 0] * MM_PER_M, rtol=1e-15)
    np.testing.assert_array_equal(df["turns1"], s.turns[:, 0])


def test_iso9283_dataframe_against_hand_computed_values(results):
    df = results["ISO9283Report"].to_dataframe()
    assert df["pose_id"].tolist() == ["P1", "<script>P2</script>"] and list(df["n"]) == [4, 4]
    p1 = df.iloc[0]
    # P1 by hand: barycentre (100, 200, 300) mm; l_j = 1, 1, 2, 2 mm; S_l = sqrt(1/3); RP = 1.5 + 3 S_l
    assert p1["rp_mm"] == pytest.approx(1.5 + 3 * math.sqrt(1 / 3), abs=1e-9)
    assert p1["l_mean_mm"] == pytest.approx(1.5, abs=1e-9) and p1["s_l_mm"] == pytest.approx(math.sqrt(1 / 3), abs=1e-9)
    assert (p1["x_mm"], p1["y_mm"], p1["z_mm"]) == pytest.approx((100.0, 200.0, 300.0), abs=1e-9)
    # AP: barycentre - commanded = (-0.3, 0.4, 0) mm, |.| = 0.5 mm
    assert (p1["ap_x_mm"], p1["ap_y_mm"], p1["ap_z_mm"]) == pytest.approx((-0.3, 0.4, 0.0), abs=1e-9)
    assert p1["ap_mm"] == pytest.approx(0.5, abs=1e-9)
    # orientation a: mean 10.0 deg vs commanded 9.5 deg
    assert p1["ap_a_deg"] == pytest.approx(0.5, abs=1e-9)


def test_fit_dataframes(results):
    w = results["WeibullFit"]
    df = w.to_dataframe()
    assert df["parameter"].tolist() == ["shape", "scale"] and df["unit"].tolist() == ["", "h"]
    np.testing.assert_array_equal(df["estimate"], [w.shape, w.scale])
    np.testing.assert_array_equal(df["ci_low"], [w.shape_ci[0], w.scale_ci[0]])
    np.testing.assert_array_equal(df["ci_high_lr"], [w.shape_ci_lr[1], w.scale_ci_lr[1]])
    np.testing.assert_allclose(df["std_error"], np.sqrt(np.diag(w.cov)))
    pl = results["PowerLawFit"].to_dataframe()
    assert pl.set_index("parameter").loc["beta", "ci_high"] == results["PowerLawFit"].beta_ci[1]
    rf = results["RobotErrorFit"]
    df = rf.to_dataframe()
    assert df["parameter"].tolist() == list(rf.fit.names) and len(df) == len(rf.fit.names)
    for _, row in df.iterrows():
        angle = row["parameter"].split("_")[0] in ("theta", "alpha", "beta")  # DH angles; a, d, tool_x: lengths
        assert row["unit"] == ("deg" if angle else "mm")
        factor = DEG_PER_RAD if angle else MM_PER_M
        assert row["estimate"] == pytest.approx(rf.sigmas.get(row["parameter"], np.nan) * factor, rel=1e-14, nan_ok=True)
        lo, hi = rf.intervals[row["parameter"]]
        assert (row["ci_low"], row["ci_high"]) == pytest.approx((lo * factor, hi * factor), rel=1e-14)
    cal = results["RobotCalibration"]
    df = cal.to_dataframe().set_index("parameter")
    assert df.loc["a_2", "unit"] == "mm" and df.loc["theta_2", "unit"] == "deg"
    assert df.loc["a_2", "estimate"] == pytest.approx(cal.offsets["a_2"] * MM_PER_M, rel=1e-14)
    assert df.loc["theta_2", "std_error"] == pytest.approx(cal.std_errors["theta_2"] * DEG_PER_RAD, rel=1e-14)
    g = results["CalibrationResult_generic"].to_dataframe()
    assert g["parameter"].tolist() == ["p", "<q>"] and g["unit"].tolist() == ["", ""]
    np.testing.assert_array_equal(g["value"], results["CalibrationResult_generic"].parameters)
    rg = results["RegressionFit"]
    df = rg.to_dataframe().set_index("parameter")
    assert df.loc["slope", "estimate"] == rg.slope and df.loc["slope", "ci_low"] == rg.slope_ci[0]
    assert df.loc["intercept", "std_error"] == pytest.approx(math.sqrt(rg.cov[0, 0]))
    cmp_ = results["DegradationModelComparison"]
    df = cmp_.to_dataframe()
    assert df["model"].tolist() == list(cmp_.names) and df["model"][0] == cmp_.best
    np.testing.assert_allclose(df["weight"].sum(), 1.0)


def test_lifetime_and_forecast_tables(results):
    log = results["FailureLog"]
    df = log.to_dataframe()
    assert len(df) == log.hours.size and int(df["failure"].sum()) == log.n_failures
    np.testing.assert_array_equal(df["time_h"], log.hours)
    s = results["CalibrationSchedule"]
    d = s.to_dataframe()
    assert len(d) == s.times.size >= 1
    np.testing.assert_allclose(np.diff(np.concatenate([[0.0], d["time_h"]])), d["interval_h"])  # intervals add up
    fc = results["StudyForecast"]
    d = fc.to_dataframe()
    assert len(d) == sum(t.times.size for t in fc.targets)
    np.testing.assert_array_equal(d["reliability"], np.concatenate([t.reliability for t in fc.targets]))
    assert (d["lower"] <= d["reliability"] + 1e-15).all() and (d["reliability"] <= d["upper"] + 1e-15).all()
    h = results["HorizonValidation"].to_dataframe()
    row = results["HorizonValidation"].rows[0]
    assert h["relative_error"][0] == pytest.approx((row.predicted - row.observed) / row.observed)
    hist = results["ReliabilityResult"].to_dataframe()
    assert list(hist.columns) == ["samples", "reliability", "ci_low", "ci_high"]
    assert len(hist) == len(results["ReliabilityResult"].history) >= 1
    assert hist["samples"].iloc[-1] == results["ReliabilityResult"].samples


def test_missing_pandas_names_the_install(results, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(KinrelError, match=r"ReliabilityMap.to_dataframe: needs pandas.*pip install pandas"):
        results["ReliabilityMap"].to_dataframe()
    with pytest.raises(KinrelError, match="pip install pandas"):
        results["WeibullFit"].to_dataframe()


# ============================================================================ progress
def test_progress_bar_writes_through_tqdm(capsys):
    with display.ProgressBar(min_seconds=0.0) as bar:
        bar({"fraction": 0.5, "samples": 1234, "reliability": 0.998, "half_width": 1e-4, "label": "compact"})
    err = capsys.readouterr().err
    assert "compact" in err and "N=1,234" in err and "R=0.998000" in err
    with display.ProgressBar(enabled=False, min_seconds=0.0) as bar:
        bar({"fraction": 0.5})
    assert capsys.readouterr().err == ""


def test_cli_bar_is_the_library_bar_gated_on_a_terminal(capsys):
    from kinrel.cli._common import progress_bar
    bar = progress_bar(enabled=True, min_seconds=0.0)
    assert isinstance(bar, display.ProgressBar)
    assert bar.enabled == sys.stderr.isatty()  # pytest captures stderr: not a terminal
    with bar:
        bar({"fraction": 0.3, "samples": 10})
    assert capsys.readouterr().err == ""


def test_progress_bar_drives_an_estimate(study, capsys):
    from kinrel import ProgressBar, estimate
    from kinrel.reliability import Problem
    prob = Problem(study.errors, study.target("medium").q, study.tolerance, "medium")
    with ProgressBar(min_seconds=0.0) as bar:
        r = estimate(prob, "mc", samples=2000, seed=0, progress=bar)
    ref = estimate(prob, "mc", samples=2000, seed=0)
    assert r.reliability == ref.reliability  # the bar observes, never changes the number
    assert "N=" in capsys.readouterr().err
