"""Analytic reliability against independent references (chi2, ncx2, scipy MVN, Monte Carlo).

Monte Carlo references sample the same Gaussian and test the *first-order* membership
written out here independently (e.g. the cone as |(dw_x, dw_y)| <= delta), so they check
the integration, not the linearisation; each uses a 4-sigma binomial band.
"""
import numpy as np
import pytest
from scipy.stats import chi2, multivariate_normal, ncx2

from kinrel import KinrelError
from kinrel.domains import (
    AngleBox,
    Box,
    Cone,
    Coupled,
    Cylinder,
    Ellipsoid,
    GeodesicBall,
    Intersection,
    Predicate,
    Product,
    Sphere,
    circle,
)
from kinrel.geometry.rotations import matrix_to_wpr, rotvec_to_matrix, wpr_to_matrix
from kinrel.reliability.analytic.gaussian import probability, probability_batch

DEG = np.pi / 180
MM = 1e-3


def _rand_cov(seed, sp=0.5 * MM, so=2 * DEG, rho=0.6):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    C = A @ A.T
    d = np.sqrt(np.diag(C))
    C = (1 - rho) * np.eye(6) + rho * C / np.outer(d, d)
    s = np.array([sp] * 3 + [so] * 3) * rng.uniform(0.7, 1.3, 6)
    return C * np.outer(s, s)


def _mc_check(res, inside, mu, S, n=200_000, seed=0):
    x = np.random.default_rng(seed).multivariate_normal(mu, S, size=n, method="eigh")
    p = float(np.mean(inside(x)))
    se = np.sqrt(max(p * (1 - p), 1e-12) / n)
    assert abs(res.reliability - p) <= 4 * se + 3 * res.error, (res.reliability, p, se, res.method)


# ----------------------------------------------------------------------------- chi-square anchors
@pytest.mark.parametrize("k, R", [(1, 0.1987480), (2, 0.7385359), (3, 0.9707091)])
def test_isotropic_sphere_anchors(k, R):
    s = 0.4 * MM
    res = probability(Sphere(k * s), np.zeros(3), s * s * np.eye(3))
    assert res.reliability == pytest.approx(R, abs=5e-8)
    assert res.reliability == pytest.approx(chi2.cdf(k * k, 3), rel=1e-12)
    assert res.method == "gen-chi2"


@pytest.mark.parametrize("k, F", [(5, 1.5440e-5), (6, 7.4884e-8)])
def test_isotropic_sphere_tails_relative(k, F):
    s = 0.4 * MM
    res = probability(Sphere(k * s), np.zeros(6), np.diag([s * s] * 3 + [1e-6] * 3))
    assert res.failure_probability == pytest.approx(F, rel=1e-4)
    assert res.failure_probability == pytest.approx(chi2.sf(k * k, 3), rel=1e-10)


def test_far_tail_keeps_relative_accuracy():
    s = 0.1 * MM
    res = probability(Sphere(10 * s), np.zeros(3), s * s * np.eye(3))
    assert res.failure_probability == pytest.approx(chi2.sf(100, 3), rel=1e-9)  # ~ 2e-21


@pytest.mark.parametrize("offset", [0.3, 1.0, 1.9, 2.5, 4.0])
def test_noncentral_sphere_vs_ncx2(offset):
    s = 0.5 * MM
    mu = offset * s * np.array([0.6, -0.48, 0.64])
    res = probability(Sphere(2 * s), mu, s * s * np.eye(3))
    nc = float(mu @ mu) / s**2
    assert res.reliability == pytest.approx(ncx2.cdf(4.0, 3, nc), rel=1e-10, abs=1e-14)
    assert res.failure_probability == pytest.approx(ncx2.sf(4.0, 3, nc), rel=1e-9)


def test_ellipsoid_matched_to_covariance_is_chi2():
    a = np.array([1.0, 2.0, 0.5]) * MM
    R = wpr_to_matrix([0.3, -0.4, 1.1])
    S = R @ np.diag((a / 2.5) ** 2) @ R.T  # Mahalanobis ellipsoid of radius 2.5
    res = probability(Ellipsoid(a, R), np.zeros(3), S)
    assert res.reliability == pytest.approx(chi2.cdf(2.5**2, 3), rel=1e-11)
    assert res.mahalanobis_h2 == pytest.approx(2.5**2, rel=1e-9)
    assert res.chi2_approximation == pytest.approx(chi2.cdf(2.5**2, 6), rel=1e-12)


def test_geodesic_ball_isotropic_and_cone_disc():
    s = 0.1 * DEG
    S = np.diag([1e-8] * 3 + [s * s] * 3)
    g = probability(GeodesicBall(0.25 * DEG), np.zeros(6), S)
    assert g.reliability == pytest.approx(chi2.cdf(2.5**2, 3), rel=1e-11)
    c = probability(Cone(0.25 * DEG), np.zeros(6), S)
    assert c.reliability == pytest.approx(chi2.cdf(2.5**2, 2), rel=1e-11)


# ----------------------------------------------------------------------------- boxes vs scipy
def test_box_vs_scipy_mvn():
    S = _rand_cov(3)
    mu = np.array([1e-4, -2e-4, 5e-5, 0, 0, 0])
    R = wpr_to_matrix([0.2, -0.1, 0.4])
    lo, hi = np.array([-0.8, -1.0, -0.4]) * MM, np.array([0.6, 1.2, 0.9]) * MM
    res = probability(Box(lower=lo, upper=hi, rotation=R), mu, S)
    Sy = R.T @ S[:3, :3] @ R
    ref = multivariate_normal(R.T @ mu[:3], Sy).cdf(hi, lower_limit=lo)
    assert res.reliability == pytest.approx(ref, abs=2e-6)  # scipy's own QMC accuracy
    assert res.error < 1e-9


def test_angle_box_vs_scipy_mvn():
    S = _rand_cov(4)
    mu = np.array([0, 0, 0, 0.5, -0.2, 0.1]) * DEG
    d = np.radians([3.0, 2.0, 4.0])
    res = probability(AngleBox(d), mu, S)
    ref = multivariate_normal(mu[3:], S[3:, 3:]).cdf(d, lower_limit=-d)
    assert res.reliability == pytest.approx(ref, abs=2e-6)
    zyx = probability(AngleBox(d, "zyx"), mu, S)  # (yaw, pitch, roll) bound (dw_z, dw_y, dw_x)
    ref2 = multivariate_normal(mu[3:], S[3:, 3:]).cdf(d[::-1], lower_limit=-d[::-1])
    assert zyx.reliability == pytest.approx(ref2, abs=2e-6)


def test_absolute_angle_box_uses_the_wpr_jacobian():
    wpr0 = np.radians([20.0, 50.0, -30.0])
    Rn = wpr_to_matrix(wpr0)
    # independent Jacobian of W,P,R(R_nom exp(dw)) by central differences
    J = np.zeros((3, 3))
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        J[:, i] = (matrix_to_wpr(Rn @ rotvec_to_matrix(e)) - matrix_to_wpr(Rn @ rotvec_to_matrix(-e))) / (2 * h)
    S = _rand_cov(5, so=0.8 * DEG)
    d = np.radians([3.0, 3.0, 3.0])
    res = probability(AngleBox(d, mode="absolute", nominal_rotation=Rn), np.zeros(6), S)
    Sa = J @ S[3:, 3:] @ J.T
    ref = multivariate_normal(np.zeros(3), Sa).cdf(d, lower_limit=-d)
    assert res.reliability == pytest.approx(ref, abs=1e-5)
    # the gimbal artefact: the absolute box is stricter than the deviation box near P = 90 deg
    near = wpr_to_matrix(np.radians([0.0, 88.0, 0.0]))
    r_abs = probability(AngleBox(d, mode="absolute", nominal_rotation=near), np.zeros(6), S).reliability
    r_dev = probability(AngleBox(d), np.zeros(6), S).reliability
    assert r_abs < r_dev - 0.05
    with pytest.raises(KinrelError, match="gimbal"):
        probability(AngleBox(d, mode="absolute", nominal_rotation=wpr_to_matrix([0, np.pi / 2, 0])), np.zeros(6), S)


# ----------------------------------------------------------------------------- every domain vs MC
def _hyp(a, b):
    return np.hypot(a, b)


_CASES = {
    "cylinder": (Cylinder(1 * MM, 2 * MM), lambda x: (_hyp(x[:, 0], x[:, 1]) <= MM) & (np.abs(x[:, 2]) <= MM)),
    "cylinder_positive_axis": (
        Cylinder(1 * MM, 1.5 * MM, [0, 1, 1], "positive"),
        lambda x: (np.linalg.norm(x[:, :3] - np.outer(x[:, :3] @ [0, 2**-0.5, 2**-0.5], [0, 2**-0.5, 2**-0.5]), axis=1) <= MM)
        & (x[:, :3] @ [0, 2**-0.5, 2**-0.5] >= 0) & (x[:, :3] @ [0, 2**-0.5, 2**-0.5] <= 1.5 * MM),
    ),
    "sphere_correlated": (Sphere(1 * MM, [1e-4, 0, 0]), lambda x: np.linalg.norm(x[:, :3] - [1e-4, 0, 0], axis=1) <= MM),
    "ellipsoid": (
        Ellipsoid([1 * MM, 0.6 * MM, 1.4 * MM], wpr_to_matrix([0.5, 0.2, -0.3])),
        lambda x: np.sum(((x[:, :3] @ wpr_to_matrix([0.5, 0.2, -0.3])) / [1 * MM, 0.6 * MM, 1.4 * MM]) ** 2, 1) <= 1,
    ),
    "box": (Box([0.8 * MM, 1 * MM, 0.5 * MM]), lambda x: np.all(np.abs(x[:, :3]) <= [0.8 * MM, MM, 0.5 * MM], 1)),
    "angle_box": (AngleBox(np.radians([3, 2, 3])), lambda x: np.all(np.abs(x[:, 3:]) <= np.radians([3, 2, 3]), 1)),
    "cone": (Cone(3 * DEG), lambda x: _hyp(x[:, 3], x[:, 4]) <= 3 * DEG),
    "geodesic": (GeodesicBall(4 * DEG), lambda x: np.linalg.norm(x[:, 3:], axis=1) <= 4 * DEG),
    "coupled": (Coupled(1 * MM, 4 * DEG), lambda x: (_hyp(x[:, 0], x[:, 1]) / MM) ** 2 + (_hyp(x[:, 3], x[:, 4]) / (4 * DEG)) ** 2 <= 1),
    "coupled_height": (
        Coupled(1 * MM, 4 * DEG, 2 * MM),
        lambda x: ((_hyp(x[:, 0], x[:, 1]) / MM) ** 2 + (_hyp(x[:, 3], x[:, 4]) / (4 * DEG)) ** 2 <= 1) & (np.abs(x[:, 2]) <= MM),
    ),
    "insertion_correlated": (
        Product(Cylinder(1 * MM, 2 * MM), AngleBox(np.radians([3, 3, 3]))),
        lambda x: (_hyp(x[:, 0], x[:, 1]) <= MM) & (np.abs(x[:, 2]) <= MM) & np.all(np.abs(x[:, 3:]) <= 3 * DEG, 1),
    ),
    "sphere_x_cone": (
        Product(Sphere(1.2 * MM), Cone(3 * DEG)),
        lambda x: (np.linalg.norm(x[:, :3], axis=1) <= 1.2 * MM) & (_hyp(x[:, 3], x[:, 4]) <= 3 * DEG),
    ),
    "box_intersection": (
        Intersection(Box([1 * MM] * 3), Box([2 * MM, 0.5 * MM, 2 * MM], rotation=wpr_to_matrix([0, 0, np.pi / 4]))),
        lambda x: np.all(np.abs(x[:, :3]) <= MM, 1)
        & np.all(np.abs(x[:, :3] @ wpr_to_matrix([0, 0, np.pi / 4])) <= [2 * MM, 0.5 * MM, 2 * MM], 1),
    ),
}


@pytest.mark.parametrize("name", list(_CASES))
def test_every_domain_vs_monte_carlo(name):
    domain, inside = _CASES[name]
    S = _rand_cov(hash(name) % 1000)
    mu = np.array([1e-4, -1.5e-4, 1e-4, 0.4 * DEG, -0.3 * DEG, 0.2 * DEG])
    res = probability(domain, mu, S)
    assert 0.05 < res.reliability < 0.98
    _mc_check(res, inside, mu, S)


def test_exact_geometry_agrees_for_small_rotations():
    # with 0.3 deg orientation sigma the first-order orientation model is exact to MC precision
    S = _rand_cov(11, so=0.3 * DEG)
    d = Product(Cylinder(1 * MM, 2 * MM), Intersection(Cone(0.5 * DEG), AngleBox(np.radians([0.6, 0.6, 0.6]))))
    res = probability(d, np.zeros(6), S)
    _mc_check(res, d.contains, np.zeros(6), S, n=100_000)


# ----------------------------------------------------------------------------- planar, singular
def test_planar_circle_anisotropic_correlated():
    S2 = np.array([[0.30**2, 0.6 * 0.30 * 0.18], [0.6 * 0.30 * 0.18, 0.18**2]]) * MM**2
    mu2 = np.array([0.05, -0.02]) * MM
    res = probability(circle(0.7 * MM), mu2, S2)
    assert res.method == "gen-chi2"
    x = np.random.default_rng(7).multivariate_normal(mu2, S2, size=400_000)
    p = np.mean(np.hypot(x[:, 0], x[:, 1]) <= 0.7 * MM)
    assert abs(res.reliability - p) <= 4 * np.sqrt(p * (1 - p) / 4e5)
    # the same circle as a sphere on the 2-D marginal (dz has zero variance)
    assert probability(Sphere(0.7 * MM), mu2, S2).reliability == pytest.approx(res.reliability, rel=1e-10)


def test_singular_covariance_rank_one():
    # all variance along one direction u: R = P(|mu + t u| <= r), t ~ N(0, s^2), in closed form
    u = np.array([0.6, 0.8, 0.0])
    s = 0.4 * MM
    S = s * s * np.outer(u, u)
    mu = np.array([0.1, 0.0, 0.2]) * MM
    r = 0.9 * MM
    b = mu @ u
    disc = np.sqrt(b * b - (mu @ mu - r * r))
    t_lo, t_hi = -b - disc, -b + disc
    from scipy.stats import norm

    ref = norm.cdf(t_hi / s) - norm.cdf(t_lo / s)
    assert probability(Sphere(r), mu, S).reliability == pytest.approx(ref, rel=1e-12)


def test_limits_sigma_to_zero_and_growing_domain():
    assert probability(Sphere(MM), [0.5 * MM, 0, 0], np.zeros((3, 3))).reliability == 1.0
    assert probability(Sphere(MM), [1.5 * MM, 0, 0], np.zeros((3, 3))).reliability == 0.0
    ins = Product(Cylinder(MM, 2 * MM), AngleBox(np.radians([3, 3, 3])))
    assert probability(ins, np.zeros(6), np.zeros((6, 6))).reliability == 1.0
    assert probability(ins, np.zeros(6), 1e-30 * _rand_cov(1)).reliability == 1.0
    S = _rand_cov(2)
    Rs = [probability(Sphere(k * MM), np.zeros(6), S).reliability for k in (0.5, 1, 2, 4, 1000)]
    assert np.all(np.diff(Rs) > 0) and Rs[-1] == 1.0


# ----------------------------------------------------------------------------- product, batch, approximations
def test_uncorrelated_parts_multiply_exactly():
    S = _rand_cov(8)
    S[:3, 3:] = 0
    S[3:, :3] = 0
    d = Product(Cylinder(MM, 2 * MM), Cone(3 * DEG))
    res = probability(d, np.zeros(6), S)
    assert res.method == "product"
    rp = probability(d.position, np.zeros(6), S).reliability
    ro = probability(d.orientation, np.zeros(6), S).reliability
    assert res.reliability == pytest.approx(rp * ro, rel=1e-14)
    assert res.product_approximation == pytest.approx(rp * ro, rel=1e-14)


def test_batch_matches_single_pose():
    rng = np.random.default_rng(9)
    covs = np.stack([_rand_cov(i, sp=rng.uniform(0.3, 0.6) * MM, so=0.08 * DEG) for i in range(40)])
    means = rng.normal(0, 1e-4, (40, 6)) * np.array([1, 1, 1, 0.01, 0.01, 0.01])
    d = Product(Cylinder(MM, 2 * MM), AngleBox(np.radians([3, 3, 3])))
    b = probability_batch(d, means.reshape(4, 10, 6), covs.reshape(4, 10, 6, 6))
    assert b.reliability.shape == (4, 10) and b.fast.all()
    single = [probability(d, means[i], covs[i]).reliability for i in range(40)]
    np.testing.assert_allclose(b.reliability.ravel(), single, rtol=1e-12)
    # a non-fast structure falls back to the general engine
    b2 = probability_batch(Product(Sphere(MM), Cone(3 * DEG)), means[:2], covs[:2] * 1.0)
    assert b2.reliability.shape == (2,)


def test_approximations_are_reported():
    s = 0.3 * MM
    S = np.diag([s * s] * 3 + [(0.05 * DEG) ** 2] * 3)
    d = Product(Sphere(3 * s), GeodesicBall(1.0 * DEG))
    C = np.diag([s] * 6)[:, :3] * 0.2  # three parameters, 0.2 sigma each per axis
    res = probability(d, np.zeros(6), S, contributions=C)
    assert res.mahalanobis_h2 == pytest.approx(9.0, rel=1e-9)  # the sphere is the binding constraint
    assert res.chi2_approximation == pytest.approx(chi2.cdf(9.0, 6), rel=1e-12)
    assert res.worst_case == 1.0  # 3 * 0.2 s = 0.6 s per axis stays in the 3 s sphere
    assert "product R_P*R_O" in res.approximations
    big = probability(d, np.zeros(6), S, sensitivity=np.eye(6)[:, :2], sigma=[3 * s, 3 * s])
    assert big.worst_case == 0.0


# ----------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "mean, cov, field",
    [
        (np.zeros(6), -np.eye(6), "cov"),
        (np.zeros(6), np.eye(5), "cov"),
        (np.zeros(4), np.eye(4), "mean"),
        ([np.nan, 0, 0], np.eye(3), "mean"),
        (np.zeros(3), np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1.0]]), "cov"),
        (np.zeros(3), np.diag([1.0, 1.0, -1e-3]), "positive semi-definite"),
    ],
)
def test_bad_moments(mean, cov, field):
    with pytest.raises(KinrelError, match=field):
        probability(Sphere(MM), mean, cov)


def test_predicate_refused_with_a_pointer_to_monte_carlo():
    with pytest.raises(KinrelError, match="Monte Carlo"):
        probability(Predicate(lambda x: x[..., 0] < 0), np.zeros(6), np.eye(6))
    with pytest.raises(KinrelError, match="Monte Carlo"):
        probability(Intersection(Sphere(MM), Sphere(2 * MM, [1e-4, 0, 0])), np.zeros(3), 1e-7 * np.eye(3))


def test_gauss_legendre_rules_are_exact_and_match_numpy():
    # nodes from a tridiagonal eigen-solve + one Newton step: numpy's leggauss values, and
    # exact integration of x^k on [-1, 1] up to degree 2n - 1
    from kinrel.reliability.analytic.rules import gauss_legendre

    for n in (1, 2, 4, 8, 32, 48, 96, 128, 512):
        x, w = gauss_legendre(n)
        xr, wr = np.polynomial.legendre.leggauss(n)
        np.testing.assert_allclose(x, xr, rtol=0, atol=1e-15)
        np.testing.assert_allclose(w, wr, rtol=1e-13, atol=0)
        for k in range(0, min(2 * n, 40)):
            assert abs(w @ x**k - (2.0 / (k + 1) if k % 2 == 0 else 0.0)) < 1e-13


# ----------------------------------------------------------------------------- the chord levels in closed form
def _chord_from_levels(quads, rows, mu, S, forms):
    from kinrel.reliability.analytic.engine import build_levels

    L = build_levels(quads, rows, mu, S, forms)
    c = L["rC"][0]
    return (L["qlam"][0], L["qlam"][1], L["qd0"][0], L["qd0"][1], L["qt"][0], c[0], c[1],
            c[2] if L["nv"] == 3 else 0.0, L["rlo"][0], L["rhi"][0])


@pytest.mark.parametrize("case", ["correlated", "axial_explained", "axis_tilted"])
def test_chord_shortcut_matches_the_general_levels(case):
    # the one-pose cylinder path (chord_args, closed form) against build_levels' sequential
    # conditioning: the same ten numbers, to rounding
    from kinrel.reliability.analytic.engine import chord_args, moments
    from kinrel.reliability.analytic.linearise import linearize

    axis = [0, 1, 1] if case == "axis_tilted" else [0, 0, 1]
    quads, rows = linearize(Cylinder(MM, 2 * MM, axis))
    mu = np.array([1e-4, -2e-4, 3e-4, 0, 0, 0])
    if case == "axial_explained":  # z a combination of x and y: the row has no variance of its own (cz = 0)
        A = np.zeros((6, 2))
        A[:2] = [[0.4, 0.1], [0.0, 0.3]]
        A[2] = [0.2, -0.5]
        S = (A @ A.T) * MM**2
    else:
        S = _rand_cov(5)
    forms = moments(quads, rows, mu, S)
    fast = chord_args(quads, rows, S, forms)
    assert fast is not None
    ref = _chord_from_levels(quads, rows, mu, S, forms)
    np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-12)
    if case == "axial_explained":
        assert fast[7] == 0.0 and ref[7] == 0.0


def test_chord_shortcut_leaves_a_degenerate_disc_to_the_general_path():
    from kinrel.reliability.analytic.engine import chord_args, moments
    from kinrel.reliability.analytic.linearise import linearize

    quads, rows = linearize(Cylinder(MM, 2 * MM))
    S = np.diag([0.4, 0.0, 0.5, 0, 0, 0]) * MM**2  # no y variance: the disc's block is rank 1
    forms = moments(quads, rows, np.zeros(6), S)
    assert chord_args(quads, rows, S, forms) is None
    # and the general path still answers: P(|x| <= r) P(|z| <= h/2), independent normals
    from scipy.stats import norm

    ref = (2 * norm.cdf(MM / (0.4**0.5 * MM)) - 1) * (2 * norm.cdf(MM / (0.5**0.5 * MM)) - 1)
    assert probability(Cylinder(MM, 2 * MM), np.zeros(3), S[:3, :3]).reliability == pytest.approx(ref, rel=1e-9)
