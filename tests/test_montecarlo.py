"""Monte Carlo estimators: exact anchors, sampler exactness, determinism, honesty.

References are independent of kinrel's Monte Carlo code: chi-square closed forms
(REFERENCE.md), scipy distributions, explicit FK of perturbed models, binomial coverage.
"""
import json
import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
from scipy import special, stats

import kinrel.domains as D
from kinrel import KinrelError, KinrelWarning
from kinrel._numba import rng as RNG
from kinrel._numba import special as S
from kinrel.geometry.kinematics import fk
from kinrel.geometry.robots import get_robot
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.reliability import Problem, estimate
from kinrel.reliability import montecarlo as K
from kinrel.reliability.montecarlo import sample_deviations
from kinrel.reliability.montecarlo.compile import law_arrays
from kinrel.reliability.montecarlo.kernels import BLOCK
from kinrel.uncertainty.errormodel import ErrorModel, Mixture, TruncatedNormal, Uniform

SIG = 1e-4
ANCHORS = {1.0: 0.1987480, 2.0: 0.7385359, 3.0: 0.9707091}


def _tool_problem(radius_sigmas, *, base=False, laws=None, correlations=None, domain=None):
    """Errors only on translation elementaries: the deviation is exactly linear-Gaussian."""
    m = get_robot("puma560")
    pre = "base_" if base else "tool_"
    sig = {pre + a: SIG for a in "xyz"}
    em = ErrorModel.from_spec(m, sigma=sig, laws=laws, correlations=correlations)
    q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])
    dom = domain if domain is not None else D.Sphere(radius_sigmas * SIG)
    return Problem(em, q, dom)


def _fanuc_problem(cfg="medium"):
    m = get_robot("fanuc_lrmate200id7l")
    rng = np.random.default_rng(7)
    sig = {}
    for i in range(1, 7):
        for p in ("theta", "alpha"):
            sig[f"{p}_{i}"] = np.radians(rng.uniform(0.03, 0.07))
        for p in ("a", "d"):
            sig[f"{p}_{i}"] = rng.uniform(0.01, 0.05) * 1e-3
    em = ErrorModel.from_spec(
        m, sigma=sig, correlations=[("theta_2", "theta_3", 0.42), ("alpha_4", "alpha_5", 0.38), ("a_2", "d_4", -0.21)]
    )
    dom = D.Product(D.Cylinder(1e-3, 2e-3, "tool_z"), D.AngleBox(np.radians([3.0, 3.0, 3.0])))
    return Problem(em, m.configuration(cfg), dom, cfg)


def _covers(res, truth, slack=0.0):
    return res.ci[0] - slack <= truth <= res.ci[1] + slack


# ----------------------------------------------------------------------------- special functions
def test_ndtri_ndtr_match_scipy_in_both_tails():
    p = np.concatenate([np.logspace(-300, -1, 200), np.linspace(0.01, 0.99, 99), 1 - np.logspace(-16, -1, 50)])
    ours = np.array([S.ndtri(v) for v in p])
    ref = special.ndtri(p)
    assert np.allclose(ours, ref, rtol=1e-13, atol=1e-13)
    x = np.linspace(-37, 8, 301)
    assert np.allclose([S.ndtr(v) for v in x], special.ndtr(x), rtol=1e-12, atol=0)
    # the complement keeps its relative precision in the upper tail (scipy: ndtr(-x))
    assert np.allclose([S.ndtrc(v) for v in -x], special.ndtr(x), rtol=1e-12, atol=0)
    assert np.allclose([S.npdf(v) for v in x], stats.norm.pdf(x), rtol=1e-14, atol=0)


@pytest.mark.parametrize(
    "law, ref",
    [
        (Uniform(2e-4), stats.uniform(-2e-4, 4e-4)),
        (TruncatedNormal(1e-4, -0.5e-4, 2e-4), stats.truncnorm(-0.5, 2.0, scale=1e-4)),
        (Mixture(0.3, (-1e-4, 0.5e-4), (0.4e-4, 0.8e-4)), None),
    ],
)
def test_non_normal_laws_sampled_exactly(law, ref):
    p = _tool_problem(3.0, laws={"tool_x": law})
    X, _ = sample_deviations(p, 40_000, seed=3)
    x = X[:, 0]  # tool_x error = dp_x exactly
    cdf = ref.cdf if ref is not None else law.cdf
    assert stats.kstest(x, cdf).pvalue > 1e-3
    assert abs(x.mean() - law.offset) < 5 * law.std / np.sqrt(x.size)
    assert abs(x.std() - law.std) < 0.02 * law.std
    # quantiles through the njit copula path agree with scipy / the law's own ppf
    u = np.array([1e-12, 1e-6, 0.01, 0.3, 0.5, 0.9, 1 - 1e-9])
    codes, par = law_arrays((law,))
    ours = np.array([S.law_quantile(codes[0], par[0], special.ndtri(v)) for v in u])
    if ref is not None:
        assert np.allclose(ours, ref.ppf(u), rtol=1e-9, atol=1e-15)
    else:  # mixture: check the CDF (lower half) and the survival function (upper half) directly
        w, (m1, m2), (s1, s2) = law.weight, law.means, law.sigmas
        lower = w * stats.norm.cdf(ours, m1, s1) + (1 - w) * stats.norm.cdf(ours, m2, s2)
        upper = w * stats.norm.sf(ours, m1, s1) + (1 - w) * stats.norm.sf(ours, m2, s2)
        lo = u <= 0.5
        assert np.allclose(lower[lo], u[lo], rtol=1e-10, atol=0)
        assert np.allclose(upper[~lo], 1 - u[~lo], rtol=1e-6, atol=0)


def test_gaussian_copula_correlation_is_exact():
    rho = 0.6
    p = _tool_problem(3.0, laws={"tool_x": Uniform(2e-4)}, correlations=[("tool_x", "tool_y", rho)])
    X, _ = sample_deviations(p, 40_000, seed=4)
    spearman = stats.spearmanr(X[:, 0], X[:, 1]).statistic
    assert abs(spearman - 6 / np.pi * np.arcsin(rho / 2)) < 0.015


def test_kernel_deviation_matches_explicit_fk_of_perturbed_arms():
    p = _fanuc_problem("extended")
    X, inside, E = sample_deviations(p, 50, seed=1, return_parameters=True)
    m = p.model
    Tn = fk(m, p.q)
    for i in range(0, 50, 5):
        T = fk(m.with_parameters(dict(zip(p.errors.names, E[i]))), p.q, limits="ignore")
        dp = Tn[:3, :3].T @ (T[:3, 3] - Tn[:3, 3])
        dw = matrix_to_rotvec(Tn[:3, :3].T @ T[:3, :3])
        assert np.allclose(X[i], np.r_[dp, dw], atol=1e-14, rtol=0)
    assert np.array_equal(inside, p.domain.contains(X))
    # the sampled parameters have the model's covariance
    X2, _, E2 = sample_deviations(p, 20_000, seed=2, return_parameters=True)
    C = np.corrcoef(E2.T)
    i, j = p.errors.names.index("theta_2"), p.errors.names.index("theta_3")
    assert abs(C[i, j] - 0.42) < 0.03
    assert np.allclose(E2.std(axis=0), p.errors.std, rtol=0.04)


@pytest.mark.parametrize("scale", [1.0, 30.0])
def test_lane_kernel_equals_the_one_sample_helpers_bitwise(scale):
    """The lane kernels repeat the one-sample arithmetic (normals, L z and laws, chain,
    deviation): the same samples to the bit, with correlations and a non-normal law. At
    30 x the sigmas, rotation deviations of about 0.02-0.04 rad put some lanes of most lane
    groups past SERIES_MAX: the lane kernel's general path (sin/cos where needed) is checked."""
    from kinrel.reliability.montecarlo.kernels import SERIES_MAX, _deviation, _params_from_z, _pose

    m = get_robot("fanuc_lrmate200id7l")
    base = _fanuc_problem("medium")
    names = base.errors.names
    em = ErrorModel.from_spec(m, sigma=dict(zip(names, scale * base.errors.std)), laws={"d_3": Uniform(4e-5)},
                              mean={nm: 0.3 * s for nm, s in zip(names, base.errors.std)},  # offsets: every rounding counts
                              correlations=[("theta_2", "theta_3", 0.42), ("a_2", "d_4", -0.21)])
    p = Problem(em, base.q, base.domain)
    n = 300
    X, inside, E = sample_deviations(p, n, seed=3, return_parameters=True)
    cp = K.compile_errors(p)
    a = cp.args()
    kinds, vals, c0, s0, pmap, cidx, consts = a[:7]
    laws = a[7:15]
    assert laws[-1].size == 1 and laws[4].size == 2  # one non-normal row, two off-diagonal terms
    key, _ = RNG.seed_key(3)
    Z = np.empty((n, cp.k))
    RNG.normals_block(np.uint64(key), np.int64(0), Z, RNG.ZIG_X, RNG.ZIG_R)
    e, R, pp, x = np.empty(cp.k), np.empty((3, 3)), np.empty(3), np.empty(6)
    for i in range(n):
        _params_from_z(Z[i], e, *laws)
        assert np.array_equal(E[i], e)
        _pose(kinds, vals, c0, s0, pmap, cidx, consts, e, R, pp)
        _deviation(R, pp, x)
        assert np.array_equal(X[i], x)
    rot = [names.index(nm) for nm in names if nm.startswith(("theta", "alpha"))]
    big = np.abs(E[:, rot]) >= SERIES_MAX  # the deviation the kernel tests (mean included)
    assert big.any() == (scale > 1.0)  # the general path was taken, or never
    if scale > 1.0:
        assert big[:256].reshape(4, 64, -1).any(axis=(1, 2)).all() and not big.all()


@pytest.mark.parametrize("k", [24, 7])
def test_lane_first_order_deviation_is_j_times_e_summed_in_order(k):
    """_lane_linear (J e per lane, four parameters per pass, then the rest) equals NumPy's
    column-by-column sum in parameter order, bit for bit."""
    from kinrel.reliability.montecarlo.kernels import LANES, _lane_linear

    rng = np.random.default_rng(4)
    J = rng.normal(size=(6, k))
    J[3:, 0:2] = 0.0  # a rotation-free pair
    J[3:, 4] = 0.0  # half a pair: the full pass
    J[:, 5] = 0.0
    E = rng.normal(size=(k, LANES))
    XL = np.empty((7, LANES))
    _lane_linear(J, E, XL)
    ref = np.zeros((6, LANES))
    for j in range(k):
        ref = ref + J[:, j:j + 1] * E[j]
    assert np.array_equal(XL[:6], ref)


# ----------------------------------------------------------------------------- anchors
@pytest.mark.parametrize("r", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("base", [False, True])
def test_mc_chi2_anchors(r, base):
    p = _tool_problem(r, base=base)
    res = estimate(p, "mc", samples=1 << 18, seed=11, confidence=0.999, baselines=False)
    assert res.samples == 1 << 18 and res.exact and res.model == "exact kinematics"
    assert _covers(res, ANCHORS[r])
    assert len(res.history) >= 1 and res.history[-1][0] == 1 << 18


@pytest.mark.parametrize("method", ["qmc", "lhs"])
def test_qmc_lhs_chi2_anchor(method):
    p = _tool_problem(2.0)
    res = estimate(p, method, seed=5, ci_half_width=2e-3, confidence=0.999, baselines=False)
    assert _covers(res, ANCHORS[2.0])
    assert res.half_width <= 2e-3


def test_cv_exact_when_linear_and_reports_vrf():
    p = _tool_problem(2.0, base=True)
    res = estimate(p, "cv", seed=1, baselines=False)
    # the first-order model is exact here: Y == C for every sample
    assert res.details["discordant"] == 0
    assert abs(res.reliability - ANCHORS[2.0]) < 1e-6
    assert _covers(res, ANCHORS[2.0])


def test_cv_on_fanuc_matches_long_mc_and_reduces_variance():
    p = _fanuc_problem("extended")
    ref = estimate(p, "mc", samples=1 << 21, seed=99, baselines=False)
    res = estimate(p, "cv", seed=3, ci_half_width=5e-4, baselines=False)
    assert res.details["variance_reduction"] > 20
    assert res.samples < 200_000
    # the two intervals (independent seeds) overlap
    assert res.ci[0] <= ref.ci[1] and ref.ci[0] <= res.ci[1]
    assert "first_order_bias" in res.details


def _split_problem():
    """Tool translations (isotropic, sigma SIG) and a tool rotation error (sigma 1 mrad):
    |dp| and the deviation angle |dw| are independent with closed-form laws."""
    m = get_robot("puma560")
    em = ErrorModel.from_spec(m, sigma={"tool_x": SIG, "tool_y": SIG, "tool_z": SIG, "tool_rz": 1e-3})
    q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])
    return Problem(em, q, D.Product(D.Sphere(2.0 * SIG), D.GeodesicBall(1.5e-3)))


@pytest.mark.parametrize("method", ["mc", "qmc", "lhs", "cv"])
def test_position_and_orientation_reliabilities_from_the_same_samples(method):
    p = _split_problem()
    r_pos, r_ori = ANCHORS[2.0], special.erf(1.5 / np.sqrt(2.0))  # chi_3 CDF at 2, 2 Phi(1.5) - 1
    kw = dict(samples=1 << 17) if method in ("mc", "cv") else dict(ci_half_width=2e-3)
    res = estimate(p, method, seed=3, confidence=0.999, baselines=False, **kw)
    for val, ci, truth in ((res.position_reliability, res.details["position_ci"], r_pos),
                           (res.orientation_reliability, res.details["orientation_ci"], r_ori)):
        assert ci[0] <= val <= ci[1]
        assert ci[0] <= truth <= ci[1]
    assert _covers(res, r_pos * r_ori)  # independent parts: R = R_P R_O
    if method == "mc":
        # inside both <= inside each part, sample by sample (same samples)
        assert res.reliability <= min(res.position_reliability, res.orientation_reliability)
        X, inside = sample_deviations(p, 1 << 17, seed=3)
        assert res.reliability == inside.mean()
        assert res.position_reliability == np.mean(np.linalg.norm(X[:, :3], axis=1) <= 2.0 * SIG)


def test_parts_not_reported_for_coupled_domains():
    p = _tool_problem(2.0, domain=D.Coupled(2.0 * SIG, 0.05))
    res = estimate(p, "mc", samples=1 << 14, seed=1, baselines=False)
    assert res.position_reliability is None and res.orientation_reliability is None
    p = _tool_problem(2.0)  # position only: the orientation part is certain
    res = estimate(p, "mc", samples=1 << 14, seed=1, baselines=False)
    assert res.orientation_reliability == 1.0 and res.position_reliability == res.reliability


def test_table9_mc_agrees_with_analytic():
    import kinrel.reliability.analytic as an
    m = get_robot("planar_2r")
    em = ErrorModel.from_spec(m, sigma={"a_1": 0.2e-3, "a_2": 0.2e-3, "theta_1": np.radians(0.05 / 60), "theta_2": np.radians(0.07)})
    p = Problem(em, m.configuration("table9"), D.circle(0.7e-3))
    a = an.probability(p.domain, p.first_order.mean, p.first_order.cov)
    assert abs(a.reliability - 0.9372) < 5e-5
    res = estimate(p, "mc", seed=21, ci_half_width=5e-4, baselines=False)
    assert _covers(res, a.reliability, a.error)


def test_interval_coverage_on_repeated_runs():
    p = _tool_problem(2.0)
    cp = K.compile_errors(p)
    from kinrel.reliability.montecarlo.stopping import wilson

    hits = 0
    runs = 200
    for s in range(runs):
        key, _ = RNG.seed_key(1000 + s)
        c = K.count_inside(cp, key, 0, 2048).sum(axis=0)
        lo, hi = wilson(int(c[0]), int(c[3]), 0.95)
        hits += lo <= ANCHORS[2.0] <= hi
    # 95 % intervals: binomial(200, 0.95) lies in [180, 200] with probability > 0.999
    assert 180 <= hits <= 200


# ----------------------------------------------------------------------------- determinism
def test_same_seed_same_result_for_any_chunking():
    p = _fanuc_problem("medium")
    cp = K.compile_errors(p)
    key, _ = RNG.seed_key(77)
    whole = K.count_inside(cp, key, 0, 10 * BLOCK, linear=True)
    parts = np.vstack([K.count_inside(cp, key, s * BLOCK, n * BLOCK, linear=True) for s, n in ((0, 3), (3, 1), (4, 6))])
    assert np.array_equal(whole, parts)
    X, _ = sample_deviations(p, 3000, seed=77)
    X2, _ = sample_deviations(p, 1000, seed=77)
    assert np.array_equal(X[:1000], X2)
    r1 = estimate(p, "mc", samples=5 * BLOCK + 17, seed=77, baselines=False)
    assert r1.reliability == (whole[:5, 0].sum() + _partial(cp, key)) / (5 * BLOCK + 17)


def _partial(cp, key):
    c = K.count_inside(cp, key, 5 * BLOCK, 17)
    return int(c[0, 0])


_SCRIPT = r"""
import json, sys, numpy as np, warnings
warnings.simplefilter("ignore")
sys.path.insert(0, {tests!r})
from test_montecarlo import _fanuc_problem
from kinrel.reliability import estimate
p = _fanuc_problem("medium")
out = {{}}
for m, kw in (("mc", dict(samples=50_000)), ("cv", dict(ci_half_width=1e-3)), ("is", dict(samples=300)), ("qmc", dict(samples=4096))):
    r = estimate(p, m, seed=5, baselines=False, **kw)
    out[m] = [r.reliability, r.samples, r.position_reliability, r.orientation_reliability]
import numba
out["threads"] = numba.get_num_threads()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_identical_results_for_1_and_2_threads():
    tests = os.path.dirname(__file__)
    res = []
    for n in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=n)
        out = subprocess.run([sys.executable, "-c", _SCRIPT.format(tests=tests)], env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        res.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert res[0]["threads"] == 1
    t1, t2 = res[0].pop("threads"), res[1].pop("threads")
    assert t1 != t2 or t2 == 1
    assert res[0] == res[1]


def test_memory_bounded_for_large_runs():
    p = _tool_problem(2.0)
    estimate(p, "mc", samples=4096, seed=1, baselines=False)
    tracemalloc.start()
    estimate(p, "mc", samples=1 << 23, seed=1, baselines=False)
    estimate(p, "qmc", samples=1 << 19, seed=1, baselines=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 64e6


# ----------------------------------------------------------------------------- honesty
def test_bad_inputs_raise():
    p = _tool_problem(2.0)
    for kw in (dict(samples=0), dict(samples=-5), dict(samples=1.5), dict(ci_half_width=0), dict(ci_half_width=-1e-3),
               dict(max_samples=0), dict(time_budget=0), dict(confidence=1.0), dict(bogus=1), dict(seed="x")):
        with pytest.raises(KinrelError):
            estimate(p, "mc", **kw)
    with pytest.raises(KinrelError):
        sample_deviations(p, 0)
    with pytest.raises(KinrelError):
        estimate(_tool_problem(2.0, laws={"tool_x": Uniform(1e-4)}), "cv")


def test_unreachable_target_warns_and_records():
    p = _tool_problem(2.0)
    with pytest.warns(KinrelWarning, match="not reached"):
        r = estimate(p, "mc", ci_half_width=1e-5, max_samples=1 << 16, seed=1, baselines=False)
    assert r.warnings and "not reached" in r.warnings[0]
    assert r.details["converged"] is False
    with pytest.warns(KinrelWarning, match="time_budget"):
        r = estimate(p, "mc", ci_half_width=1e-6, time_budget=0.05, seed=1, baselines=False)
    assert r.details["converged"] is False


def test_progress_stability_and_history():
    p = _tool_problem(2.0)
    seen = []
    r = estimate(p, "mc", seed=2, ci_half_width=3e-3, stability=True, progress=seen.append, baselines=False)
    assert seen and set(seen[0]) == {"samples", "reliability", "half_width", "fraction"}
    assert r.details["converged"] and r.details["stability"] <= 1e-3
    ns = [h[0] for h in r.history]
    assert ns == sorted(ns) and ns[-1] == r.samples
    assert all(lo <= R <= hi for _, R, lo, hi in r.history)
    r2 = estimate(p, "mc", seed=2, interval="clopper-pearson", samples=4096, baselines=False)
    assert r2.ci[0] <= r2.reliability <= r2.ci[1]


def test_baselines_and_auto():
    p = _fanuc_problem("compact")
    plain = estimate(p, "mc", seed=1, ci_half_width=2e-3)
    assert "baselines" not in plain.details  # opt-in: they cost an extra Monte Carlo run
    r = estimate(p, "mc", seed=1, ci_half_width=2e-3, baselines=True)
    assert (r.reliability, r.ci, r.samples) == (plain.reliability, plain.ci, plain.samples)
    b = r.details["baselines"]
    assert b["joint_clearance"]["parameters"] == [f"theta_{i}" for i in range(1, 7)]
    assert b["joint_clearance"]["reliability"] >= r.ci[0]  # fewer error sources
    assert b["worst_case"]["reliability"] in (0.0, 1.0)
    assert r.details["baselines_samples"] == b["joint_clearance"]["samples"] == 1 << 17
    assert r.details["baselines_elapsed_s"] > 0.0
    a = estimate(p, "auto", seed=2, baselines=False)
    assert a.exact and a.details["auto"]["method_used"] == "cv" and a.ci is not None
    assert a.ci[0] <= r.ci[1] + 1e-3 and r.ci[0] - 1e-3 <= a.ci[1]


# ----------------------------------------------------------------------------- cv at any confidence
def _base_rotation_problem(sigma=0.09):
    """One error, a rotation e ~ N(0, sigma^2) about the base z axis, and a position sphere.

    The tool point moves on a circle of radius rho about the axis: |dp| = 2 rho |sin(e/2)|
    exactly, so R = P(|e| <= 2 asin(r / (2 rho))) = 2 Phi(2 asin(r / (2 rho)) / sigma) - 1,
    while the first-order control uses |dp| ~ rho |e|: a few discordant samples per run.
    """
    m = get_robot("puma560")
    q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])
    p = fk(m, q)[:3, 3]
    rho = float(np.hypot(p[0], p[1]))
    r = 2.0 * rho * sigma
    truth = 2.0 * stats.norm.cdf(2.0 * np.arcsin(r / (2.0 * rho)) / sigma) - 1.0
    return Problem(ErrorModel.from_spec(m, sigma={"base_rz": sigma}), q, D.Sphere(r)), truth, rho


@pytest.mark.parametrize("confidence", [0.99, 0.999])
def test_cv_floor_follows_the_requested_confidence(confidence):
    # exactly linear: Y == C for every sample, so the interval is the honesty floor alone;
    # with no discordant sample in n, the floor must be at least the exact (Clopper-Pearson)
    # upper limit of the discordance rate at the same confidence (it was the 95 % one)
    n = 1 << 14
    res = estimate(_tool_problem(2.0, base=True), "cv", samples=n, seed=1, confidence=confidence)
    assert res.details["discordant"] == 0
    z = stats.norm.ppf(0.5 + 0.5 * confidence)
    p_upper = stats.beta.ppf(0.5 + 0.5 * confidence, 1, n)  # Clopper-Pearson upper limit of 0 of n
    assert res.half_width >= z * np.sqrt(p_upper / n)


@pytest.mark.parametrize("confidence", [0.99, 0.999])
def test_cv_interval_coverage_at_high_confidence(confidence):
    p, truth, rho = _base_rotation_problem()
    X, _, E = sample_deviations(p, 200, seed=1, return_parameters=True)
    assert np.allclose(np.linalg.norm(X[:, :3], axis=1), 2 * rho * np.abs(np.sin(E[:, 0] / 2)), rtol=0, atol=1e-15)
    runs, hits, disc = 400, 0, []
    for s in range(runs):
        r = estimate(p, "cv", samples=1 << 14, seed=s, confidence=confidence)
        hits += r.ci[0] <= truth <= r.ci[1]
        disc.append(r.details["discordant"])
    assert 0 < np.mean(disc) < 30  # the regime of the honesty floor
    # misses beyond the binomial (runs, 1 - confidence) upper 1e-3 tail fail
    assert runs - hits <= stats.binom.isf(1e-3, runs, 1 - confidence)


# ----------------------------------------------------------------------------- failures are not silenced
def test_a_bug_in_the_first_order_form_propagates(monkeypatch):
    from kinrel.reliability.montecarlo import compile as C

    def broken(domain):
        raise RuntimeError("bug in linearize")

    monkeypatch.setattr(C, "linearize", broken)
    p = _tool_problem(2.0)
    for method in ("mc", "cv", "auto"):
        with pytest.raises(RuntimeError, match="bug in linearize"):
            estimate(p, method, samples=4096, seed=1)


def test_a_domain_without_first_order_form_still_samples():
    # absolute W,P,R angles at the gimbal lock have no first-order form (linearize raises
    # the expected KinrelError): Monte Carlo still runs, the control variate is refused
    from kinrel.geometry.rotations import wpr_to_matrix

    m = get_robot("puma560")
    em = ErrorModel.from_spec(m, sigma={"tool_rx": 1e-2, "tool_ry": 1e-2, "tool_rz": 1e-2})
    dom = D.AngleBox([0.05, 0.05, 0.05], mode="absolute", nominal_rotation=wpr_to_matrix([0.0, np.pi / 2, 0.0]))
    p = Problem(em, np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1]), dom)
    r = estimate(p, "mc", samples=1 << 14, seed=1)
    assert r.details["first_order"] is None and "gimbal lock" in r.details["first_order_note"]
    with pytest.raises(KinrelError, match="first-order"):
        estimate(p, "cv", samples=4096, seed=1)
    a = estimate(p, "auto", samples=4096, seed=1)
    assert a.details["auto"]["method_used"] == "mc"


def test_first_order_value_solved_once_per_problem(monkeypatch):
    from kinrel.reliability.montecarlo import results

    calls = []
    real = results.probability

    def counting(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(results, "probability", counting)
    p = _fanuc_problem("medium")
    estimate(p, "auto", seed=1, ci_half_width=2e-3, baselines=True)
    estimate(p, "cv", seed=2, samples=4096)
    assert len(calls) == 1

    def broken(*args, **kw):
        raise RuntimeError("bug in probability")

    monkeypatch.setattr(results, "probability", broken)
    with pytest.raises(RuntimeError, match="bug in probability"):
        estimate(_fanuc_problem("medium"), "mc", samples=4096, seed=1)
