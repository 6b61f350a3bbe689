"""Second-order and unscented propagation, the generalised normal law, and their estimators.

References, all independent of the code under test: central finite differences of the
exact forward kinematics of perturbed models (``RobotModel.with_parameters`` + ``fk``),
direct sampling of the quadratic form, the closed-form moments of cos/sin of Gaussians
(planar 2R with joint errors only), Monte Carlo of the exact kinematics with its interval
(the fused sampler), and scipy.stats.gennorm.
"""
import math

import numpy as np
import pytest
from scipy import stats

import kinrel.domains as D
from kinrel import KinrelError
from kinrel.geometry import fk, get_robot
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.reliability import estimate
from kinrel.reliability.problem import Problem
from kinrel.uncertainty import ErrorModel, GeneralizedNormal, Normal, Uniform
from kinrel.uncertainty.secondorder import parameter_hessian, propagate_second_order, quadratic_moments
from kinrel.uncertainty.sigmapoints import exact_deviations_checked, law_kurtosis, unscented


def _exact_dev(model, q, values):
    T0 = fk(model, q, limits="ignore")
    D_ = np.linalg.inv(T0) @ fk(model.with_parameters(values), q, limits="ignore")
    return np.r_[D_[:3, 3], matrix_to_rotvec(D_[:3, :3])]


def _fd_hessian_entries(model, q, pairs, h=1e-4):
    names = model.parameter_names
    out = []
    for i, j in pairs:
        def f(si, sj):
            d = {}
            d[names[i]] = d.get(names[i], 0.0) + si * h
            d[names[j]] = d.get(names[j], 0.0) + sj * h
            return _exact_dev(model, q, d)
        out.append((f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / (4 * h * h))
    return np.array(out)


def _urdf_model():
    from kinrel.geometry.urdf import read_urdf

    return read_urdf("examples/urdf/ur5_robot.urdf", tip_link="tool0")


@pytest.mark.parametrize("robot,q", [
    ("fanuc_lrmate200id7l", [10, 50, 20, 30, -110, 40]),
    ("fanuc_lrmate200id7l", [0, 50, 33.2, 0, -123.2, 0]),  # elbow 2 deg from stretched
    ("ur5e", [20, -60, 80, -30, 45, 10]),
    ("franka_panda", [10, -20, 15, -100, 20, 90, 30]),
])
def test_hessian_matches_central_differences(robot, q):
    m = get_robot(robot)
    q = np.deg2rad(q)
    H = parameter_hessian(m, q)
    P = len(m.parameter_names)
    rng = np.random.default_rng(3)
    pairs = [(int(a), int(b)) for a, b in rng.integers(P, size=(40, 2))] + [(k, k) for k in rng.integers(P, size=8)]
    fd = _fd_hessian_entries(m, q, pairs)
    got = np.array([H[:, i, j] for i, j in pairs])
    assert np.max(np.abs(got - fd)) < 2e-7 * max(1.0, np.abs(H).max())
    assert np.allclose(H, np.swapaxes(H, -1, -2), atol=1e-14)


def test_hessian_of_a_urdf_arm():
    m = _urdf_model()
    assert m.convention == "frame"
    q = np.deg2rad([15, -50, 70, -40, 60, 20])[: m.n]
    H = parameter_hessian(m, q)
    P = len(m.parameter_names)
    rng = np.random.default_rng(5)
    pairs = [(int(a), int(b)) for a, b in rng.integers(P, size=(30, 2))]
    fd = _fd_hessian_entries(m, q, pairs)
    assert np.max(np.abs(np.array([H[:, i, j] for i, j in pairs]) - fd)) < 2e-7 * max(1.0, np.abs(H).max())


def test_quadratic_moments_against_sampling_the_quadratic_form():
    rng = np.random.default_rng(11)
    k, m = 4, 3
    J = rng.normal(size=(m, k))
    H = rng.normal(size=(m, k, k))
    H = 0.5 * (H + np.swapaxes(H, -1, -2))
    A = rng.normal(size=(k, k))
    S = 0.05 * A @ A.T + 0.02 * np.eye(k)
    mu = 0.1 * rng.normal(size=k)
    mean, cov, k3, k4 = quadratic_moments(J, H, mu, S)
    n = 2_000_000
    e = rng.multivariate_normal(mu, S, size=n)
    y = e @ J.T + 0.5 * np.einsum("ni,kij,nj->nk", e, H, e)
    se = y.std(axis=0) / math.sqrt(n)
    assert np.all(np.abs(y.mean(axis=0) - mean) < 5 * se)
    C = np.cov(y.T)
    assert np.allclose(C, cov, rtol=0.01, atol=0.01 * np.abs(cov).max())
    z = y - y.mean(axis=0)
    kap3 = (z**3).mean(axis=0)
    kap4 = (z**4).mean(axis=0) - 3 * ((z**2).mean(axis=0)) ** 2
    scale = np.diag(cov)
    assert np.allclose(kap3, k3, atol=0.03 * scale**1.5)
    assert np.allclose(kap4, k4, atol=0.08 * scale**2)


# ---------------------------------------------------------------------------- planar 2R closed forms
def _two_r(s1, s2):
    m = get_robot("planar_2r")
    return m, ErrorModel.from_spec(m, sigma={"theta_1": s1, "theta_2": s2})


def _two_r_exact(q, s1, s2):
    """Exact mean (2,) and covariance (2, 2) of the world position under theta errors (cos/sin of Gaussians)."""
    l1, l2 = 0.35, 0.25
    t1, t12 = q[0], q[0] + q[1]
    v1, v12 = s1**2, s1**2 + s2**2
    mx = l1 * math.cos(t1) * math.exp(-v1 / 2) + l2 * math.cos(t12) * math.exp(-v12 / 2)
    my = l1 * math.sin(t1) * math.exp(-v1 / 2) + l2 * math.sin(t12) * math.exp(-v12 / 2)

    def e_prod(f, g, a, b, va, vb, cab):
        # E f(a + x) g(b + y) for jointly normal (x, y), var va, vb, cov cab; f, g in {cos, sin}
        vp, vm = va + vb + 2 * cab, va + vb - 2 * cab
        cp, cm = math.exp(-vp / 2), math.exp(-vm / 2)
        if (f, g) == ("c", "c"):
            return 0.5 * (math.cos(a - b) * cm + math.cos(a + b) * cp)
        if (f, g) == ("s", "s"):
            return 0.5 * (math.cos(a - b) * cm - math.cos(a + b) * cp)
        if (f, g) == ("s", "c"):
            return 0.5 * (math.sin(a + b) * cp + math.sin(a - b) * cm)
        return 0.5 * (math.sin(a + b) * cp - math.sin(a - b) * cm)  # c, s

    terms = [(l1, t1, v1), (l2, t12, v12)]
    c11 = {"c": 0.0, "s": 0.0}
    ex = {}
    for f, g in (("c", "c"), ("s", "s"), ("c", "s")):
        tot = 0.0
        for la, a, va in terms:
            for lb, b, vb in terms:
                cab = min(va, vb)  # cov(e1, e1 + e2) = s1^2, cov(e1 + e2, e1 + e2) = v12
                tot += la * lb * e_prod(f, g, a, b, va, vb, cab)
        ex[f + g] = tot
    del c11
    cov = np.array([[ex["cc"] - mx**2, ex["cs"] - mx * my], [ex["cs"] - mx * my, ex["ss"] - my**2]])
    return np.array([mx, my]), cov


@pytest.mark.parametrize("sig", [0.02, 0.05])
def test_two_r_second_order_moments_against_closed_forms(sig):
    q = np.deg2rad([40.0, 35.0])
    m, em = _two_r(sig, 0.8 * sig)
    so = propagate_second_order(em, q)
    R = fk(m, q)[:3, :3]
    p0 = fk(m, q)[:2, 3]
    mean_w, cov_w = _two_r_exact(q, sig, 0.8 * sig)
    # the tool frame of a planar arm: dp = R^T (p - p0); its xy block rotates by the in-plane angle
    R2 = R[:2, :2]
    mean_t = R2.T @ (mean_w - p0)
    cov_t = R2.T @ cov_w @ R2
    # second order: the mean to O(sigma^4), the covariance to O(sigma^4) (its O(sigma^2) term is first order)
    scale = 0.6
    assert np.allclose(so.mean[:2], mean_t, atol=0.2 * scale * sig**4)
    assert np.allclose(so.cov[:2, :2], cov_t, atol=1.5 * scale**2 * sig**4)
    # the first-order mean (0) is off by the O(sigma^2) term the second order catches
    assert np.max(np.abs(mean_t)) > 50 * np.max(np.abs(so.mean[:2] - mean_t))
    # dw_z = e1 + e2 exactly: mean 0, variance s1^2 + s2^2
    assert so.mean[5] == pytest.approx(0.0, abs=1e-18)
    assert so.cov[5, 5] == pytest.approx(sig**2 * (1 + 0.64), rel=1e-12)


def test_two_r_unscented_exact_to_fourth_order():
    # one joint error, k = 1: alpha = 1, kappa = 2 puts the points at +-sqrt(3) sigma, which matches E e^4 = 3 sigma^4,
    # so E cos(theta + e) is exact up to the sigma^6 term
    q = np.deg2rad([40.0, 35.0])
    for sig in (0.05, 0.1):
        m, em = _two_r(sig, 0.0)
        ut = unscented(em, q, alpha=1.0, kappa=2.0)
        mean_w, cov_w = _two_r_exact(q, sig, 0.0)
        R2 = fk(m, q)[:2, :2]
        p0 = fk(m, q)[:2, 3]
        err = np.max(np.abs(ut.mean[:2] - R2.T @ (mean_w - p0)))
        assert err < 0.6 * sig**6  # the sigma^6 remainder of cos: (15 - 9) / 720 ... well below sigma^4 / 8
        assert ut.cov[5, 5] == pytest.approx(sig**2, rel=1e-12)  # dw_z = e1: linear, exact


def test_unscented_is_exact_on_a_linear_deviation():
    m = get_robot("puma560")
    em = ErrorModel.from_spec(m, sigma={"tool_x": 1e-3, "tool_y": 2e-3, "tool_z": 5e-4},
                              correlations=[("tool_x", "tool_y", 0.3)])
    q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])
    ut = unscented(em, q)
    assert np.allclose(ut.mean, 0.0, atol=1e-15)
    assert np.allclose(ut.cov[:3, :3], em.covariance, rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("robot", ["fanuc_lrmate200id7l", "franka_panda", "urdf"])
def test_exact_deviations_match_perturbed_models(robot):
    m = _urdf_model() if robot == "urdf" else get_robot(robot)
    em = ErrorModel.from_spec(m, groups={"encoder": 1e-3, "manufacturing": 1e-4, "misalignment": 1e-3, "tool": 1e-4,
                                         "base": 1e-4})
    q = np.deg2rad([10, 40, 10, 20, -90, 30, 15])[: m.n]
    rng = np.random.default_rng(2)
    E = 3 * rng.normal(size=(3, em.size)) * em.std
    got = exact_deviations_checked(em, m.to_mechanical(q), E)
    for r in range(3):
        want = _exact_dev(m, q, dict(zip(em.names, E[r])))
        assert np.allclose(got[r], want, atol=1e-12)


# ---------------------------------------------------------------------------- exact Monte Carlo
def _insertion_problem(scale, q_deg):
    import kinrel

    st = kinrel.load_study("examples/fanuc_lrmate200id7l_insertion.toml")
    return Problem(st.errors.scaled(scale), np.deg2rad(q_deg), st.tolerance)


#: (sigma scale, joints in deg) of the moment checks against exact sampling (1e6 fast, 1e7 slow).
MOMENT_CASES = [
    (1.0, [0, 50, 20, 0, -110, 0]),          # the insertion study's extended target
    (5.0, [0, 50, 33.2, 0, -123.2, 0]),     # elbow 2 deg from stretched, sigma x5
    (20.0, [0, 50, 33.2, 0, -123.2, 0]),    # and x20
]


@pytest.mark.parametrize("scale,q_deg", MOMENT_CASES)
def test_second_order_moments_against_exact_monte_carlo(scale, q_deg):
    from kinrel.reliability.montecarlo import sample_deviations

    p = _insertion_problem(scale, q_deg)
    so = propagate_second_order(p.errors, p.q, limits="ignore")
    n = 1_000_000
    x = sample_deviations(p, n, seed=1)[0]
    se = x.std(axis=0) / math.sqrt(n)
    assert np.all(np.abs(x.mean(axis=0) - so.mean) < 4.5 * se + 1e-15)
    v = x.var(axis=0)
    v_se = v * math.sqrt(2.0 / n) * 1.5  # + kurtosis allowance
    assert np.all(np.abs(v - np.diag(so.cov)) < 4.5 * v_se + 1e-24)
    if scale == 20.0:  # the mean shift is resolved: the first-order mean (J mu = 0) is rejected
        k = int(np.argmax(np.abs(so.mean_shift[:3]) / se[:3]))
        assert abs(x.mean(axis=0)[k] - so.first_mean[k]) > 6 * se[k]
        # the skewness of the quadratic model against the sample's (its interval ~ sqrt(6 / n))
        z = (x - x.mean(axis=0)) / x.std(axis=0)
        g1 = (z**3).mean(axis=0)
        assert np.all(np.abs(g1[:3] - so.skewness[:3]) < 5 * math.sqrt(6.0 / n) + 0.1 * np.abs(so.skewness[:3]))


# ---------------------------------------------------------------------------- generalised normal
@pytest.mark.parametrize("shape", [0.8, 1.0, 2.0, 5.0])
def test_generalized_normal_against_scipy(shape):
    lw = GeneralizedNormal(2e-3, shape)
    ref = stats.gennorm(shape, scale=lw.scale)
    assert ref.std() == pytest.approx(lw.std, rel=1e-12)
    assert ref.stats(moments="k") + 3 == pytest.approx(lw.kurtosis, rel=1e-10)
    u = np.array([1e-6, 0.01, 0.3, 0.5, 0.7, 0.99, 1 - 1e-6])
    assert np.allclose(lw.ppf(u), ref.ppf(u), rtol=1e-9, atol=1e-18)
    assert law_kurtosis(lw) == pytest.approx(ref.stats(moments="k") + 3, rel=1e-10)


def test_generalized_normal_limits_and_sampling():
    assert GeneralizedNormal(1.0, 2.0).kurtosis == pytest.approx(3.0, rel=1e-12)
    assert GeneralizedNormal(1.0, 1.0).kurtosis == pytest.approx(6.0, rel=1e-12)
    assert GeneralizedNormal(1.0, 100.0).kurtosis == pytest.approx(1.8, rel=0.02)  # towards the uniform
    m = get_robot("planar_2r")
    em = ErrorModel.from_spec(m, laws={"theta_1": GeneralizedNormal(0.01, 1.0), "theta_2": Uniform(0.01)})
    x = em.sample(200_000, rng=4)
    assert stats.kstest(x[:, 0], stats.gennorm(1.0, scale=GeneralizedNormal(0.01, 1.0).scale).cdf).pvalue > 1e-3
    assert em.scaled(2.0).laws[0] == GeneralizedNormal(0.02, 1.0)
    with pytest.raises(KinrelError, match="shape"):
        GeneralizedNormal(1.0, 0.1)


def test_unscented_beta_from_the_laws():
    m = get_robot("planar_2r")
    em = ErrorModel.from_spec(m, laws={"theta_1": GeneralizedNormal(0.01, 1.0), "theta_2": Normal(0.01)})
    ut = unscented(em, np.deg2rad([40, 35]))
    assert ut.beta == pytest.approx((6.0 + 3.0) / 2 - 1)


# ---------------------------------------------------------------------------- estimators
def test_estimators_on_a_linear_deviation_equal_the_chi2_law():
    m = get_robot("puma560")
    s = 1e-3
    em = ErrorModel.from_spec(m, sigma={f"tool_{a}": s for a in "xyz"})
    p = Problem(em, np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1]), D.Sphere(2 * s))
    truth = stats.chi2(3).cdf(4.0)
    for method in ("second_order", "unscented"):
        r = estimate(p, method)
        assert r.reliability == pytest.approx(truth, abs=1e-8)
        assert r.exact is False
    v = estimate(p, "second_order").details["validity"]
    assert v["trusted"] and abs(v["r_shift"]) < 1e-12


def test_second_order_refuses_non_normal_laws_and_unscented_takes_them():
    m = get_robot("planar_2r")
    em = ErrorModel.from_spec(m, laws={"theta_1": Uniform(0.01)})
    p = Problem(em, np.deg2rad([40, 35]), D.Sphere(5e-3))
    with pytest.raises(KinrelError, match="normal"):
        estimate(p, "second_order")
    r = estimate(p, "unscented")
    assert 0 < r.reliability <= 1 and any("non-normal" in n for n in r.notes)
    assert r.details["beta"] == pytest.approx(0.8)


# ---------------------------------------------------------------------------- the skew correction
@pytest.mark.parametrize("case", ["mixed", "linear-dominated", "pure-chi2"])
def test_quadratic_interval_probability(case):
    from kinrel.reliability.analytic.secondorder import quadratic_interval_probability

    rng = np.random.default_rng(21)
    if case == "pure-chi2":  # q = sum u_i^2 (b = 0, B = 2 I): the chi-square(3) law, exactly
        for lo, hi in ((-np.inf, 4.0), (1.0, 2.5), (0.5, np.inf)):
            want = stats.chi2(3).cdf(hi) - stats.chi2(3).cdf(lo)
            assert quadratic_interval_probability(0.0, np.zeros(3), 2 * np.eye(3), lo, hi) == pytest.approx(want, abs=1e-6)
        return
    k = 3
    b = rng.normal(size=k) * (0.3 if case == "mixed" else 3.0)
    B = rng.normal(size=(k, k))
    B = B + B.T
    n = 1_000_000
    u = rng.normal(size=(n, k))
    q = 0.2 + u @ b + 0.5 * np.einsum("ni,ij,nj->n", u, B, u)
    for lo, hi in ((-1.0, 1.0), (-np.inf, 0.5), (0.0, np.inf), (2.0, 5.0)):
        p = float(((q >= lo) & (q <= hi)).mean())
        got = quadratic_interval_probability(0.2, b, B, lo, hi)
        assert abs(got - p) < 4.5 * math.sqrt(p * (1 - p) / n) + 1e-6


def test_skew_correction_against_monte_carlo_at_the_stretched_elbow():
    # joint errors on J2, J3 (1 deg) at the stretched elbow, a slab tight along the direction whose first-order
    # variance vanishes there: the deviation along it is a skewed quadratic form; first order is off by ~0.02
    from kinrel.uncertainty import propagate

    model = get_robot("fanuc_lrmate200id7l")
    em = ErrorModel.from_spec(model, sigma={"theta_2": np.deg2rad(1.0), "theta_3": np.deg2rad(1.0)})
    q = np.deg2rad([0, 50, 35.2, 0, -90, 0])
    V = np.linalg.eigh(propagate(em, q, limits="ignore").cov[:3, :3])[1][:, [1, 0, 2]]
    V[:, 2] *= np.linalg.det(V)
    p = Problem(em, q, D.Box(half_widths=[0.3e-3, 1.0, 1.0], rotation=V))
    ex = estimate(p, "mc", samples=1 << 20, seed=5)
    first = estimate(p, "analytic").reliability
    r = estimate(p, "second_order")
    assert abs(first - ex.reliability) > 10 * ex.half_width  # first order fails here
    assert abs(r.reliability - ex.reliability) < ex.half_width + 1e-3
    assert abs(r.details["gaussian_reliability"] - ex.reliability) > 5 * ex.half_width  # the Gaussian moments alone do not
    assert r.details["skew_correction"]["rows"]
    assert not r.details["validity"]["trusted"]


@pytest.mark.parametrize("shape", [0.5, 1.0, 2.0, 5.0, 30.0])
def test_generalized_normal_kernel_quantile(shape):
    # the Numba quantile at Gaussian copula values against scipy's inverse incomplete gamma functions
    from scipy import special as sp

    from kinrel._numba.special import GENNORM, law_quantile

    scale = 1.3
    par = np.array([scale, shape, math.lgamma(1 / shape), 0, 0, 0, 0])
    ys = np.concatenate([np.linspace(-8.5, 8.5, 171), [1e-3, -1e-3, 0.3]])
    for y in ys:
        a, tail = 1 / shape, 2 * sp.ndtr(-abs(y))
        t = sp.gammainccinv(a, tail) if tail < 0.5 else sp.gammaincinv(a, sp.erf(abs(y) / math.sqrt(2)))
        want = math.copysign(scale * t**a, y)
        assert law_quantile(GENNORM, par, y) == pytest.approx(want, rel=1e-12, abs=0.0)


def test_generalized_normal_in_monte_carlo():
    # a linear deviation (tool translation) with a Laplace-like law: R of a slab is the law's own probability
    m = get_robot("puma560")
    lw = GeneralizedNormal(1e-3, 1.2)
    em = ErrorModel.from_spec(m, laws={"tool_x": lw}, sigma={"tool_y": 1e-3})
    h = 1.5e-3
    p = Problem(em, np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1]), D.Box(lower=[-h, -1, -1], upper=[h, 1, 1]))
    want = stats.gennorm(1.2, scale=lw.scale).cdf(h) - stats.gennorm(1.2, scale=lw.scale).cdf(-h)
    r = estimate(p, "mc", samples=1 << 20, seed=2, confidence=0.999)
    assert r.ci[0] <= want <= r.ci[1]
    ut = estimate(p, "unscented")  # exact moments of a linear deviation, Gaussian shape: an approximation
    assert ut.details["cov"][0][0] == pytest.approx(lw.std**2, rel=1e-12)


# ---------------------------------------------------------------------------- validity: assess and maps
def test_validity_trusts_a_linear_pose_and_flags_the_stretched_elbow_slab():
    from kinrel.reliability.analytic.secondorder import TRUST_SHIFT, envelope_warning, first_order_validity
    from kinrel.uncertainty import propagate

    m = get_robot("puma560")
    em = ErrorModel.from_spec(m, sigma={f"tool_{a}": 1e-3 for a in "xyz"})
    v = first_order_validity(Problem(em, np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1]), D.Sphere(2e-3)))
    assert v["trusted"] and envelope_warning(v) is None
    model = get_robot("fanuc_lrmate200id7l")
    em = ErrorModel.from_spec(model, sigma={"theta_2": np.deg2rad(1.0), "theta_3": np.deg2rad(1.0)})
    q = np.deg2rad([0, 50, 35.2, 0, -90, 0])
    V = np.linalg.eigh(propagate(em, q, limits="ignore").cov[:3, :3])[1][:, [1, 0, 2]]
    V[:, 2] *= np.linalg.det(V)
    p = Problem(em, q, D.Box(half_widths=[0.6e-3, 1.0, 1.0], rotation=V))
    v = first_order_validity(p)
    ex = estimate(p, "mc", samples=1 << 18, seed=9)
    first = estimate(p, "analytic").reliability
    assert abs(first - ex.reliability) > 1e-2 and not v["trusted"] and abs(v["r_shift"]) > TRUST_SHIFT
    assert v["r_shift"] == pytest.approx(ex.reliability - first, abs=3 * ex.half_width)  # the shift estimates the error
    assert "outside the first-order envelope" in envelope_warning(v)


def test_assess_cli_reports_the_envelope(capsys, tmp_path):
    import json

    from kinrel.cli import main
    from kinrel.reliability import problems
    from kinrel.reliability.analytic.secondorder import first_order_validity
    from kinrel.study.files import load_study

    main(["assess", "examples/fanuc_lrmate200id7l_insertion.toml", "--json"])
    recs = json.loads(capsys.readouterr().out)["results"]
    assert all(r["first_order_validity"]["trusted"] for r in recs)
    study = tmp_path / "elbow.toml"
    study.write_text('[study]\nname = "elbow"\n[robot]\nname = "fanuc_lrmate200id7l"\n[errors.sigma_deg]\ntheta_2 = 3.0\n'
                     'theta_3 = 3.0\n[[targets]]\nname = "elbow2"\njoints_deg = [0, 50, 33.2, 0, -123.2, 0]\n'
                     '[tolerance.position]\ntype = "sphere"\nradius_mm = 60.0\n')
    main(["assess", str(study)])
    out = capsys.readouterr().out
    v = first_order_validity(problems(load_study(str(study)))[0])
    assert ("outside the first-order envelope" in out) is (not v["trusted"])
    main(["assess", str(study), "--method", "mc", "--samples", "4096"])
    assert "first-order envelope" not in capsys.readouterr().out  # the warning is the analytic method's


def test_map_envelope_layer():
    import kinrel
    from kinrel.reliability.analytic.secondorder import TRUST_SHIFT, first_order_validity
    from kinrel.workspace.maps import joint_map

    st = kinrel.load_study("examples/fanuc_lrmate200id7l_insertion.toml")
    em = st.errors.scaled(20.0)
    q0 = np.deg2rad([0, 50, 20, 0, -110, 0])
    plain = joint_map(em, st.tolerance, q0, joints=(1, 2), ranges=np.deg2rad([[20, 60], [0, 30]]), sizes=(3, 2))
    assert plain.first_order_shift is None and plain.envelope is None  # off by default: it costs several times R
    m = joint_map(em, st.tolerance, q0, joints=(1, 2), ranges=np.deg2rad([[20, 60], [0, 30]]), sizes=(3, 2),
                  validity=True)
    assert np.array_equal(m.reliability, plain.reliability, equal_nan=True)
    assert m.first_order_shift.shape == m.reliability.shape == (3, 2)
    assert np.array_equal(m.envelope, m.reachable & (np.abs(m.first_order_shift) <= TRUST_SHIFT))
    i, j = 1, 1
    v = first_order_validity(Problem(em, m.q[i, j], st.tolerance))  # the one-pose path
    assert m.first_order_shift[i, j] == pytest.approx(v["r_shift"], abs=1e-9)


# ----------------------------------------------------------------------------- study files
def _gennorm_study(tmp_path, law: str) -> str:
    text = open("examples/fanuc_lrmate200id7l_insertion.toml", encoding="utf-8").read()
    assert "[errors.sigma_deg]" in text
    text = text.replace("[errors.sigma_deg]", f"[errors.laws]\ntheta_2 = {law}\n\n[errors.sigma_deg]", 1)
    p = tmp_path / "gennorm.toml"
    p.write_text(text, encoding="utf-8")
    return str(p)


def test_study_file_declares_a_generalised_normal_law(tmp_path):
    import kinrel

    st = kinrel.load_study(_gennorm_study(tmp_path, '{ type = "gennorm", sigma_deg = 0.05, shape = 1.0 }'))
    law = st.errors.laws[st.errors.names.index("theta_2")]
    assert isinstance(law, GeneralizedNormal)
    assert law.sigma == pytest.approx(math.radians(0.05), rel=1e-12) and law.shape == 1.0
    # the Laplace law's kurtosis (6) is what the unscented method sees
    assert law.kurtosis == pytest.approx(stats.laplace.stats(moments="k") + 3, rel=1e-12)
    r = kinrel.assess(st, method="unscented")
    assert all(0.0 < x.reliability < 1.0 for x in r)
    mc = kinrel.assess(st, method="mc", samples=40_000)  # the fused sampler draws the law from the file too
    assert all(m.method == "mc" and 0.0 < m.reliability < 1.0 for m in mc)


@pytest.mark.parametrize("law, message", [
    ('{ type = "gennorm", sigma_deg = 0.05 }', "shape"),
    ('{ type = "gennorm", sigma_deg = 0.05, shape = 0.1 }', "[0.5, 100]"),
    ('{ type = "gennorm", sigma_mm = 0.05, shape = 1.0 }', "angle unit"),
    ('{ type = "gennorm", sigma_deg = 0.05, shape = "wide" }', "shape"),
])
def test_study_file_generalised_normal_errors(tmp_path, law, message):
    import kinrel

    with pytest.raises(KinrelError, match=None) as exc:
        kinrel.load_study(_gennorm_study(tmp_path, law))
    assert message in str(exc.value)


@pytest.mark.slow
@pytest.mark.parametrize("scale,q_deg", MOMENT_CASES)
def test_second_order_moments_against_1e7_exact_samples(scale, q_deg):
    # the reference: 1e7 samples of the exact kinematics (ten independent streams of 1e6, summed)
    from kinrel.reliability.montecarlo import sample_deviations

    p = _insertion_problem(scale, q_deg)
    so = propagate_second_order(p.errors, p.q, limits="ignore")
    s1, s2, s3 = np.zeros(6), np.zeros(6), np.zeros(6)
    n = 0
    for seed in range(10):
        x = sample_deviations(p, 1_000_000, seed=100 + seed)[0] - so.first_mean  # centred near 0: no cancellation
        s1 += x.sum(axis=0)
        s2 += (x * x).sum(axis=0)
        s3 += (x * x * x).sum(axis=0)
        n += x.shape[0]
    m1 = s1 / n
    var = s2 / n - m1 ** 2
    mu3 = s3 / n - 3 * m1 * s2 / n + 2 * m1 ** 3
    se = np.sqrt(var / n)
    assert np.all(np.abs(m1 - (so.mean - so.first_mean)) < 4.5 * se + 1e-15)
    assert np.all(np.abs(var - np.diag(so.cov)) < 4.5 * var * math.sqrt(2.0 / n) * 1.5 + 1e-24)
    g1 = mu3 / var ** 1.5
    # the skewness of the quadratic model against the samples' (standard error ~ sqrt(6 / n) = 7.7e-4)
    assert np.all(np.abs(g1[:3] - so.skewness[:3]) < 5 * math.sqrt(6.0 / n) + 0.05 * np.abs(so.skewness[:3]))
