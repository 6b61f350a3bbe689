"""Tolerance domains: membership, margins, Numba encoding, dicts, validation."""
import numpy as np
import pytest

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
    as_deviation,
    circle,
    contains_encoded,
    contains_lanes,
    from_dict,
    margin_encoded,
)
from kinrel.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix, rotx, wpr_to_matrix

DEG = np.pi / 180


def _x(dp=(0, 0, 0), dw=(0, 0, 0)):
    return np.array([*dp, *dw], float)


def _all_domains():
    Rb = wpr_to_matrix([0.3, -0.2, 0.1])
    return [
        Sphere(1e-3, [1e-4, 0, 0]),
        Ellipsoid([1e-3, 2e-3, 5e-4], wpr_to_matrix([0.1, 0.2, 0.3]), [0, 1e-4, 0]),
        Cylinder(1e-3, 2e-3),
        Cylinder(1e-3, 2e-3, [1, 1, 0], "positive", [0, 0, 1e-4]),
        Cylinder(1e-3, 2e-3, "tool_x", "negative"),
        circle(7e-4, (1e-4, 0)),
        Box([1e-3, 1e-3, np.inf]),
        Box(lower=[-1e-3, -2e-3, -1e-3], upper=[1e-3, 0, 2e-3], rotation=Rb),
        AngleBox(np.radians([3, 3, 3])),
        AngleBox(np.radians([3, 2, 4]), "zyx"),
        AngleBox(np.radians([3, 2, 4]), "wpr", "absolute", wpr_to_matrix([0.2, 1.2, 0.5])),
        Cone(0.05),
        Cone(0.05, [0, 1, 1]),
        GeodesicBall(0.06),
        Coupled(1e-3, 0.05),
        Coupled(1e-3, 0.05, 2e-3, side="positive"),
        Product(Cylinder(1e-3, 2e-3), AngleBox(np.radians([3, 3, 3]))),
        Intersection(Sphere(1e-3), Box([5e-4] * 3), Cone(0.04)),
        Intersection(Product(Sphere(2e-3), GeodesicBall(0.1)), Coupled(1e-3, 0.05)),
    ]


def _points(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(0, 8e-4, (n, 3)), rng.normal(0, 0.04, (n, 3))], -1)


@pytest.mark.parametrize("d", _all_domains(), ids=lambda d: type(d).__name__)
def test_margin_encoded_agrees_with_vectorised_margin(d):
    x = _points()
    codes, params = d.encode()
    assert codes.dtype == np.int64 and params.dtype == np.float64
    m = d.margin(x)
    me = np.array([margin_encoded(codes, params, xi) for xi in x])
    np.testing.assert_allclose(me, m, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d.contains(x), m >= 0)
    assert 0 < d.contains(x).mean() < 1  # the sample straddles the boundary


def _hard_points(n=2000, seed=3):
    """Large rotations (up to pi), gimbal lock (P = +-90 deg) and the usual small ones."""
    rng = np.random.default_rng(seed)
    x = _points(n, seed)
    big = rng.normal(size=(n // 4, 3))
    big *= (rng.uniform(0, np.pi, n // 4) / np.linalg.norm(big, axis=1))[:, None]
    lock = matrix_to_rotvec(wpr_to_matrix(np.c_[rng.normal(0, 0.03, 100), np.full(100, np.pi / 2), rng.normal(0, 0.03, 100)]))
    x[: n // 4, 3:] = big
    x[n // 4: n // 4 + 100, 3:] = lock
    return x


@pytest.mark.parametrize("d", _all_domains() + [AngleBox(np.radians([3, 95, 200])), Cone(np.pi), GeodesicBall(np.pi)],
                         ids=lambda d: type(d).__name__)
def test_numba_membership_paths_agree_with_contains(d):
    """contains_encoded (early exit) and contains_lanes (on R_dev itself, by group) give the
    Python membership, away from the boundary (rounding)."""
    x = np.concatenate([_points(), _hard_points()])
    codes, params = d.encode()
    m = d.margin(x)
    clear = np.abs(m) > 1e-12
    ce = np.array([contains_encoded(codes, params, xi) for xi in x])
    np.testing.assert_array_equal(ce[clear], (m >= 0)[clear])
    P = np.concatenate([rotvec_to_matrix(x[:, 3:]).reshape(-1, 9), x[:, :3]], axis=1).T.copy()
    F = np.zeros((3, x.shape[0]), dtype=bool)
    contains_lanes(codes, params, P, F)
    np.testing.assert_array_equal(F[2][clear], (m >= 0)[clear])
    prims = d.primitives()
    for g, kind in ((0, "position"), (1, "orientation")):
        part = [p for p in prims if p.kind == kind]
        want = np.ones(x.shape[0], bool)
        mp = np.full(x.shape[0], np.inf)
        for p in part:
            want &= p.contains(x)
            mp = np.minimum(mp, p.margin(x))
        ok = np.abs(mp) > 1e-12
        np.testing.assert_array_equal(F[g][ok], want[ok])


def test_membership_compiled_for_the_domain_types_only_is_the_same():
    """contains_lanes_of with present_kinds (the other types None: their code dropped at
    compile time) gives contains_lanes' lanes; a type given None counts as outside."""
    from kinrel.domains.encoding import LANE_KINDS, contains_lanes_of, present_kinds

    x = np.concatenate([_points(), _hard_points()])
    P = np.concatenate([rotvec_to_matrix(x[:, 3:]).reshape(-1, 9), x[:, :3]], axis=1).T.copy()
    for d in (Product(Cylinder(1e-3, 2e-3), AngleBox(np.radians([3, 3, 3]))),
              Product(Intersection(Box([1e-3, 2e-3, 1e-3]), Sphere(1.5e-3)), Cone(np.radians(4)))):
        codes, params = d.encode()
        kinds = present_kinds(codes)
        assert sum(k is not None for k in kinds) == len({int(codes[1 + 2 * i]) for i in range(int(codes[0]))})
        assert len(kinds) == len(LANE_KINDS)
        F = np.zeros((3, x.shape[0]), dtype=bool)
        contains_lanes(codes, params, P, F)
        F2 = np.ones_like(F)
        contains_lanes_of(codes, params, P, F2, *kinds)
        np.testing.assert_array_equal(F2, F)
        assert 0 < F[2].sum() < x.shape[0]
    contains_lanes_of(codes, params, P, F2, *([None] * len(LANE_KINDS)))
    assert not F2[2].any()


@pytest.mark.parametrize("d", _all_domains(), ids=lambda d: type(d).__name__)
def test_dict_round_trip(d):
    d2 = from_dict(d.to_dict())
    x = _points(500, 1)
    np.testing.assert_allclose(d2.margin(x), d.margin(x), rtol=0, atol=1e-14)
    assert d2.to_dict()["type"] == d.to_dict()["type"]


def test_sphere_margin_is_the_distance():
    s = Sphere(2e-3, [1e-3, 0, 0])
    assert s.margin(_x((1e-3, 0, 0))) == pytest.approx(2e-3)
    assert s.margin(_x((3e-3, 0, 0))) == pytest.approx(0, abs=1e-18)
    assert s.margin(_x((1e-3, 0, -3e-3))) == pytest.approx(-1e-3)


def test_cylinder_limits_and_sides():
    c = Cylinder(1e-3, 2e-3)
    assert c.contains(_x((0.9e-3, 0, 0.99e-3)))
    assert not c.contains(_x((0, 0, 1.01e-3)))
    assert c.margin(_x((0.5e-3, 0, 0))) == pytest.approx(0.5e-3)
    up = Cylinder(1e-3, 2e-3, side="positive")
    assert up.limits == (0.0, 2e-3)
    assert up.contains(_x((0, 0, 1.5e-3))) and not up.contains(_x((0, 0, -1e-5)))
    dn = Cylinder(1e-3, 2e-3, side="negative")
    assert dn.contains(_x((0, 0, -1.5e-3))) and not dn.contains(_x((0, 0, 1e-5)))
    # general axis: along (1, 1, 0)/sqrt2 the radial distance of (1, -1, 0) mm is sqrt2 mm
    g = Cylinder(1.5e-3, axis=[1, 1, 0])
    assert g.margin(_x((1e-3, -1e-3, 0))) == pytest.approx(1.5e-3 - np.sqrt(2) * 1e-3)
    # a circle is an infinite cylinder; planar (dx, dy) input is padded
    ci = circle(0.7e-3)
    assert ci.contains(np.array([0.5e-3, 0.4e-3])) and not ci.contains(np.array([0.6e-3, 0.4e-3]))
    assert ci.contains(_x((0, 0, 5.0)))


def test_box_and_ellipsoid():
    b = Box(lower=[-1e-3, -2e-3, 0], upper=[1e-3, 2e-3, 1e-3])
    assert b.margin(_x((0, 0, 0.5e-3))) == pytest.approx(0.5e-3)
    assert b.margin(_x((1.5e-3, 0, 0.5e-3))) == pytest.approx(-0.5e-3)
    e = Ellipsoid([1e-3, 2e-3, 3e-3])
    assert e.margin(_x((0, 2e-3, 0))) == pytest.approx(0, abs=1e-18)
    assert e.contains(_x((0, 0, 2.9e-3))) and not e.contains(_x((1.01e-3, 0, 0)))


def test_orientation_domains_exact_geometry():
    # rotation about the tool z axis does not tilt it
    assert Cone(0.01).contains(_x(dw=(0, 0, 1.0)))
    th = 0.03
    assert Cone(0.05).margin(_x(dw=(th, 0, 0))) == pytest.approx(0.05 - th, abs=1e-15)
    assert GeodesicBall(0.05).margin(_x(dw=(0.03, 0.04, 0))) == pytest.approx(0.0, abs=1e-15)
    # deviation angles: R_dev built from W,P,R is recognised
    R = wpr_to_matrix(np.radians([1.0, -2.0, 2.5]))
    x = _x(dw=matrix_to_rotvec(R))
    ab = AngleBox(np.radians([3, 3, 3]))
    np.testing.assert_allclose(ab.angles(x), np.radians([1.0, -2.0, 2.5]), atol=1e-14)
    assert ab.margin(x) == pytest.approx(np.radians(0.5))
    zyx = AngleBox(np.radians([2.4, 3, 3]), "zyx")  # yaw bound 2.4 deg < 2.5 deg
    assert not zyx.contains(x)


def test_absolute_angles_use_the_nominal_rotation():
    Rn = wpr_to_matrix(np.radians([10.0, 20.0, 30.0]))
    d = AngleBox(np.radians([1, 1, 1]), mode="absolute", nominal_rotation=Rn)
    Rdev = Rn.T @ wpr_to_matrix(np.radians([10.5, 20.0, 30.8]))
    x = _x(dw=matrix_to_rotvec(Rdev))
    np.testing.assert_allclose(d.angles(x), np.radians([0.5, 0.0, 0.8]), atol=1e-12)
    assert d.contains(x)


def test_coupled_boundary():
    c = Coupled(1e-3, 0.04)
    r = 0.5e-3
    tilt = 0.04 * np.sqrt(1 - 0.25)
    x = _x((r, 0, 0), matrix_to_rotvec(rotx(tilt)))
    assert c.margin(x) == pytest.approx(0, abs=1e-15)
    assert c.contains(_x((r, 0, 0), matrix_to_rotvec(rotx(0.99 * tilt))))
    assert not c.contains(_x((r, 0, 0), matrix_to_rotvec(rotx(1.01 * tilt))))


def test_product_and_intersection_take_the_minimum():
    p = Product(Sphere(1e-3), GeodesicBall(0.05))
    x = _x((0.5e-3, 0, 0), (0.01, 0, 0))
    assert p.margin(x) == pytest.approx(min(0.5e-3, 0.04))
    i = Intersection(Sphere(1e-3), Box([0.2e-3] * 3))
    assert i.margin(_x((0.1e-3, 0, 0))) == pytest.approx(0.1e-3)
    assert len(i.encode()[0]) == 1 + 2 * 2


def test_predicate_is_monte_carlo_only():
    pr = Predicate(lambda x: np.abs(x[..., 0]) < 1e-3)
    x = _points(100)
    np.testing.assert_array_equal(pr.contains(x), np.abs(x[:, 0]) < 1e-3)
    with pytest.raises(KinrelError, match="Predicate"):
        pr.encode()
    with pytest.raises(KinrelError):
        pr.to_dict()
    with pytest.raises(KinrelError, match="margin"):
        pr.margin(x)
    pm = Predicate(lambda x: 1e-3 - np.abs(x[..., 0]))
    np.testing.assert_allclose(pm.margin(x), 1e-3 - np.abs(x[:, 0]))


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Sphere(-1e-3), "radius"),
        (lambda: Sphere(0.0), "radius"),
        (lambda: Cylinder(1e-3, -1.0), "height"),
        (lambda: Cylinder(1e-3, 1e-3, axis="tool_w"), "axis"),
        (lambda: Cylinder(1e-3, 1e-3, axis=[0, 0, 0]), "axis"),
        (lambda: Cylinder(1e-3, 1e-3, side="up"), "side"),
        (lambda: Ellipsoid([1e-3, -1e-3, 1e-3]), "semi_axes"),
        (lambda: Ellipsoid([1e-3] * 3, axes_rotation=np.ones((3, 3))), "axes_rotation"),
        (lambda: Box(lower=[0, 0, 0], upper=[1, -1, 1]), "lower"),
        (lambda: Box([1e-3, np.nan, 1e-3]), "half_widths"),
        (lambda: Box(), "lower/upper"),
        (lambda: AngleBox([0.1, 0.1, -0.1]), "delta"),
        (lambda: AngleBox([0.1] * 3, convention="xyz"), "convention"),
        (lambda: AngleBox([0.1] * 3, mode="absolute"), "nominal_rotation"),
        (lambda: Cone(4.0), "max_tilt"),
        (lambda: GeodesicBall(-0.1), "max_angle"),
        (lambda: Coupled(1e-3, -0.1), "tilt_max"),
        (lambda: Product(GeodesicBall(0.1), Sphere(1e-3)), "position"),
        (lambda: Intersection(), "domains"),
        (lambda: Predicate(3), "func"),
        (lambda: from_dict({"type": "torus"}), "domain.type"),
        (lambda: from_dict({"type": "sphere"}), "radius"),
    ],
)
def test_invalid_inputs_name_the_field(make, field):
    with pytest.raises(KinrelError, match=field):
        make()


def test_as_deviation_shapes():
    assert as_deviation(np.zeros((4, 2))).shape == (4, 6)
    assert as_deviation(np.zeros(3)).shape == (6,)
    with pytest.raises(KinrelError, match="x"):
        as_deviation(np.zeros(4))
    with pytest.raises(KinrelError, match="finite"):
        Sphere(1e-3).contains([np.nan, 0, 0])


def test_to_dict_writes_the_constructor_arguments():
    assert Sphere(1e-3).to_dict() == {"type": "sphere", "radius": 1e-3, "center": [0.0, 0.0, 0.0]}
    # half widths are written as the lower/upper they stand for
    assert Box([1e-3, 2e-3, np.inf]).to_dict() == {
        "type": "box", "lower": [-1e-3, -2e-3, -np.inf], "upper": [1e-3, 2e-3, np.inf],
        "rotation": np.eye(3).tolist(), "center": [0.0, 0.0, 0.0]}
    # an unset nominal rotation is left out
    assert AngleBox([0.1, 0.2, 0.3]).to_dict() == {"type": "angle_box", "delta": [0.1, 0.2, 0.3], "convention": "wpr",
                                                   "mode": "deviation"}
    c = Coupled(1e-3, 0.02, side="positive", height=2e-3)
    assert c.to_dict() == {"type": "coupled", "radius_max": 1e-3, "tilt_max": 0.02, "height": 2e-3,
                           "axis": [0.0, 0.0, 1.0], "side": "positive", "center": [0.0, 0.0, 0.0]}
    assert c.limits == (0.0, 2e-3)
    d = Intersection(Product(Sphere(1e-3), GeodesicBall(0.1)), Cone(0.05)).to_dict()
    assert d == {"type": "intersection", "domains": [
        {"type": "product", "position": Sphere(1e-3).to_dict(), "orientation": {"type": "geodesic_ball", "max_angle": 0.1}},
        {"type": "cone", "max_tilt": 0.05, "axis": [0.0, 0.0, 1.0]}]}
