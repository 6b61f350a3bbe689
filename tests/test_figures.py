"""Figures: render each from small synthetic inputs and check what is drawn (not only that a file exists).

References are independent of kinrel: closed-form chi-square quantiles (chi2_2(p) = -2 ln(1 - p)),
NumPy eigen-decompositions and sample statistics, the input arrays themselves.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import matplotlib

matplotlib.use("Agg")

import matplotlib.image  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import QuadMesh  # noqa: E402
from matplotlib.container import ErrorbarContainer  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

import kinrel.domains as dom  # noqa: E402
from kinrel import KinrelError  # noqa: E402
from kinrel import report as figures  # noqa: E402
from kinrel.lifetime import NHPPPlotData  # noqa: E402

CHI2_2_95 = -2.0 * math.log(0.05)  # chi-square with 2 dof, 95 % quantile, closed form


def _patches(ax, gid):
    return [p for p in ax.patches if p.get_gid() == gid]


def _gaussian(cov, n=4000, seed=3):
    return np.random.default_rng(seed).multivariate_normal(np.zeros(len(cov)), cov, n)


def _cov3():
    A = np.array([[0.4, 0.1, 0.05], [0.0, 0.25, -0.1], [0.02, 0.03, 0.3]]) * 1e-3  # m
    return A @ A.T


# ----------------------------------------------------------------------------- pose cloud
def test_cloud_tolerance_circle_radius_in_mm_and_rectangle_in_side_plane():
    cov = _cov3()
    tol = dom.Product(dom.Cylinder(0.7e-3, 2e-3, "tool_z"), dom.AngleBox([0.05, 0.05, 0.05]))
    fig = figures.pose_cloud(_gaussian(cov), plane="xy", cov=cov, domain=tol)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    circles = [p for p in _patches(ax, "tolerance") if isinstance(p, Circle)]
    assert len(circles) == 1
    assert circles[0].get_radius() == pytest.approx(0.7)  # mm
    assert circles[0].center == pytest.approx((0.0, 0.0))
    assert ax.get_xlabel() == "tool x deviation (mm)" and ax.get_ylabel() == "tool y deviation (mm)"
    # the cylinder seen from the side: a 2r x h rectangle centred on the nominal point
    ax = figures.pose_cloud(_gaussian(cov), plane="xz", cov=cov, domain=tol).axes[0]
    (rect,) = [p for p in _patches(ax, "tolerance") if isinstance(p, Rectangle)]
    assert rect.get_width() == pytest.approx(1.4)
    assert rect.get_height() == pytest.approx(2.0)
    assert rect.get_xy() == pytest.approx((-0.7, -1.0))
    # drawn to scale: equal aspect
    assert ax.get_aspect() == 1.0


def test_cloud_sphere_section_off_centre_and_positive_side_cylinder():
    # sphere r = 1 mm centred 0.6 mm above the xy plane: section radius sqrt(1 - 0.36) = 0.8 mm
    s = dom.Sphere(1e-3, [0.2e-3, 0.0, 0.6e-3])
    ax = figures.pose_cloud(_gaussian(_cov3()), plane="xy", domain=s).axes[0]
    (c,) = [p for p in _patches(ax, "tolerance") if isinstance(p, Circle)]
    assert c.get_radius() == pytest.approx(0.8)
    assert c.center == pytest.approx((0.2, 0.0))
    # one-sided cylinder along tool x, seen in the xy plane: x from 0 to h
    cyl = dom.Cylinder(0.5e-3, 3e-3, "tool_x", side="positive")
    secs = figures.tolerance_sections(cyl, "xy")
    assert secs[0]["shape"] == "rectangle"
    assert secs[0]["lower"] == pytest.approx((0.0, -0.5e-3))
    assert secs[0]["upper"] == pytest.approx((3e-3, 0.5e-3))
    # box: rectangle of its half widths; a tilted cylinder falls back to a margin contour
    box = figures.tolerance_sections(dom.Box([1e-3, 2e-3, 3e-3]), "yz")[0]
    assert box["lower"] == pytest.approx((-2e-3, -3e-3)) and box["upper"] == pytest.approx((2e-3, 3e-3))
    tilted = figures.tolerance_sections(dom.Cylinder(1e-3, 2e-3, [1.0, 0.0, 1.0]), "xy")
    assert tilted[0]["shape"] == "margin"
    figures.pose_cloud(_gaussian(_cov3(), 500), plane="xy", domain=dom.Cylinder(1e-3, 2e-3, [1.0, 0.0, 1.0]))
    # orientation-only domain: no position section
    assert figures.tolerance_sections(dom.AngleBox([0.1, 0.1, 0.1]), "xy") == []


@pytest.mark.parametrize("plane, idx", [("xy", (0, 1)), ("xz", (0, 2)), ("yz", (1, 2))])
def test_cloud_ellipse_is_chi2_95_contour_of_the_plane_covariance(plane, idx):
    C6 = np.zeros((6, 6))
    C6[:3, :3] = _cov3()
    C6[3:, 3:] = np.eye(3) * 1e-6
    ax = figures.pose_cloud(_gaussian(C6, 1000), plane=plane, cov=C6).axes[0]
    (ell,) = _patches(ax, "ellipse")
    S = C6[np.ix_(idx, idx)] * 1e6  # mm^2
    w, V = np.linalg.eigh(S)
    assert ell.width == pytest.approx(2 * math.sqrt(CHI2_2_95 * w[1]), rel=1e-9)
    assert ell.height == pytest.approx(2 * math.sqrt(CHI2_2_95 * w[0]), rel=1e-9)
    a = math.radians(ell.angle)
    assert abs(np.dot([math.cos(a), math.sin(a)], V[:, 1])) == pytest.approx(1.0, abs=1e-9)
    # and it holds 95 % of Gaussian draws with that covariance (independent geometric check)
    z = np.random.default_rng(11).multivariate_normal(np.zeros(2), S, 40000)
    u = z[:, 0] * math.cos(a) + z[:, 1] * math.sin(a)
    v = -z[:, 0] * math.sin(a) + z[:, 1] * math.cos(a)
    inside = (u / (ell.width / 2)) ** 2 + (v / (ell.height / 2)) ** 2 <= 1
    assert inside.mean() == pytest.approx(0.95, abs=0.006)
    # nominal marker at the origin; scatter holds every point
    (nom,) = [ln for ln in ax.lines if ln.get_gid() == "nominal"]
    assert list(nom.get_xdata()) == [0.0] and list(nom.get_ydata()) == [0.0]
    (sc,) = [c for c in ax.collections if c.get_gid() == "cloud"]
    assert sc.get_offsets().shape == (1000, 2)


def test_cloud_points_are_the_samples_in_mm():
    x = np.array([[1e-3, 2e-3, 3e-3], [-1e-3, 0.5e-3, 0.0], [0.0, 0.0, 0.0]])
    ax = figures.pose_cloud(x, plane="yz").axes[0]
    (sc,) = [c for c in ax.collections if c.get_gid() == "cloud"]
    got = {tuple(np.round(p, 9)) for p in sc.get_offsets()}
    assert got == {(2.0, 3.0), (0.5, 0.0), (0.0, 0.0)}


def test_ellipse_parameters_closed_form_and_errors():
    w, h, ang = figures.ellipse_parameters(np.diag([4.0, 1.0]), 0.95)
    assert (w, h, ang) == pytest.approx((2 * math.sqrt(CHI2_2_95 * 4), 2 * math.sqrt(CHI2_2_95), 0.0))
    w, h, ang = figures.ellipse_parameters(np.diag([1.0, 9.0]), 0.5)
    assert ang == pytest.approx(90.0) and w == pytest.approx(2 * 3 * math.sqrt(-2 * math.log(0.5)))
    with pytest.raises(KinrelError, match="cov"):
        figures.ellipse_parameters(np.eye(3))
    with pytest.raises(KinrelError, match="plane"):
        figures.pose_cloud(np.zeros((3, 3)), plane="xw")


def test_cloud_3d_and_views():
    cov = _cov3()
    tol = dom.Cylinder(1e-3, 2e-3)
    fig = figures.pose_cloud_3d(_gaussian(cov, 800), cov=cov, domain=tol)
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert ax.get_zlabel() == "tool z (mm)"
    fig = figures.pose_cloud_views(_gaussian(cov, 800), cov=cov, domain=tol, planes=("xy", "xz", "yz"))
    names = [a.name for a in fig.axes if a.get_label() != "<colorbar>"]
    assert names.count("3d") == 1 and names.count("rectilinear") == 3
    assert len(fig.legends) == 1  # one shared legend


# ----------------------------------------------------------------------------- methods
def test_method_comparison_error_bars_span_the_intervals():
    res = [
        {"target": "A", "method": "analytic", "reliability": 0.97, "ci": None},
        {"target": "A", "method": "mc", "reliability": 0.968, "ci": (0.965, 0.971)},
        {"target": "A", "method": "qmc", "reliability": 0.969, "ci": (0.9685, 0.9695)},
        {"target": "B", "method": "analytic", "reliability": 0.91, "ci": None},
        {"target": "B", "method": "mc", "reliability": 0.905, "ci": (0.900, 0.910)},
        {"target": "B", "method": "qmc", "reliability": 0.907, "ci": (0.9065, 0.9075)},
    ]
    fig = figures.method_comparison(res, r_min=0.9)
    ax, ax2 = fig.axes[:2]
    assert ax.get_yscale() == "log" and ax.get_ylabel().startswith("failure probability 1 − R")
    eb = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert sorted(c.get_label() for c in eb) == ["mc", "qmc"]  # one per method with intervals
    for c in eb:  # the bars span [1 - high, 1 - low]
        segs = c.lines[2][0].get_segments()
        want = sorted((1 - r["ci"][1], 1 - r["ci"][0]) for r in res if r["method"] == c.get_label())
        got = sorted((min(s[:, 1]), max(s[:, 1])) for s in segs)
        assert np.allclose(got, want, atol=1e-12)
    marks = {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("R:")}
    assert set(marks) == {"R:analytic", "R:mc", "R:qmc"}
    assert np.allclose(sorted(marks["R:analytic"].get_ydata()), [0.03, 0.09])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["A", "B"]
    texts = {t.get_text() for t in ax.texts}
    assert {"0.03", "0.032", "0.095"} <= texts  # 1 - R, three significant digits
    # the difference panel: R - R_analytic (x 1e3) with the interval of the difference
    (dm,) = [ln for ln in ax2.lines if ln.get_gid() == "diff:mc"]
    assert np.allclose(sorted(dm.get_ydata()), [-5.0, -2.0])
    eb2 = [c for c in ax2.containers if isinstance(c, ErrorbarContainer)]
    spans = sorted((min(s[:, 1]), max(s[:, 1])) for c in eb2 for s in c.lines[2][0].get_segments())
    want = sorted([(-5.0, 1.0), (-10.0, 0.0), (-1.5, -0.5), (-3.5, -2.5)])
    assert np.allclose(spans, want, atol=1e-9)
    # without an analytic result: one panel
    assert len(figures.method_comparison([r for r in res if r["method"] != "analytic"]).axes) == 1


# ----------------------------------------------------------------------------- maps
def _grid():
    x = np.linspace(-40.0, 40.0, 9)
    y = np.linspace(-20.0, 60.0, 5)
    X, Y = np.meshgrid(x, y)
    R = 0.98 - 1e-5 * (X**2 + Y**2)
    R[X**2 + Y**2 > 45.0**2] = np.nan
    return x, y, R


def test_reliability_map_masks_unreachable_cells_and_labels_them():
    x, y, R = _grid()
    extra = np.zeros_like(R, dtype=bool)
    extra[2, 4] = True
    fig = figures.reliability_map(x, y, R, mask=extra, r_min=0.97, xlabel="x (mm)", ylabel="y (mm)")
    ax = fig.axes[0]
    (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh)]
    arr = mesh.get_array()
    want = np.isnan(R) | extra
    assert np.array_equal(np.ma.getmaskarray(arr).reshape(R.shape), want)
    assert np.allclose(arr.compressed(), R[~want])
    (bg,) = _patches(ax, "unreachable")
    assert bg.get_hatch() == "///"
    (leg,) = fig.legends  # below the axes, never over the cells
    labels = [t.get_text() for t in leg.get_texts()]
    assert "unreachable" in labels and "R = 0.97" in labels
    assert ax.get_xlabel() == "x (mm)"
    # extreme markers at the true max / min of the reachable cells
    (mx,) = [ln for ln in ax.lines if ln.get_gid() == "Rmax"]
    iy, ix = np.unravel_index(np.nanargmax(np.where(want, np.nan, R)), R.shape)
    assert (mx.get_xdata()[0], mx.get_ydata()[0]) == (x[ix], y[iy])
    with pytest.raises(KinrelError, match="shape"):
        figures.reliability_map(x, y, R.T)


def test_reliability_map_keep_out_and_boundary_maximum():
    """Excluded cells are masked and drawn apart; a maximum beside them is labelled and the interior optimum marked."""
    x = np.linspace(-4.0, 4.0, 9)
    y = np.linspace(-4.0, 4.0, 9)
    X, Y = np.meshgrid(x, y)
    R = 0.99 - 0.001 * (X**2 + Y**2)  # peak at the centre
    ex = (X**2 + Y**2) <= 1.0  # a keep-out around the peak
    fig = figures.reliability_map(x, y, R, excluded=ex, equal_aspect=True, circles=[(0.0, 0.0, 1.2, "column")])
    ax = fig.axes[0]
    (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh) and c.get_gid() == "R"]
    assert np.array_equal(np.ma.getmaskarray(mesh.get_array()).reshape(R.shape), ex)
    assert [c for c in ax.collections if c.get_gid() == "keep-out"]
    (mx,) = [ln for ln in ax.lines if ln.get_gid() == "Rmax"]
    Rv = np.where(ex, -np.inf, R)
    iy, ix = np.unravel_index(np.argmax(Rv), R.shape)
    assert (mx.get_xdata()[0], mx.get_ydata()[0]) == (x[ix], y[iy])
    assert "next to an excluded" in mx.get_label()
    (st,) = [ln for ln in ax.lines if ln.get_gid() == "Rmax_interior"]
    # the interior optimum: the best cell whose 8 neighbours are valid and that is off the grid's edge
    ok = ~ex
    best, where = -np.inf, None
    for i in range(1, 8):
        for j in range(1, 8):
            if ok[i - 1:i + 2, j - 1:j + 2].all() and R[i, j] > best:
                best, where = R[i, j], (x[j], y[i])
    assert (st.get_xdata()[0], st.get_ydata()[0]) == where
    assert ax.get_aspect() == 1.0
    assert [p for p in ax.patches if p.get_gid() == "keep-out-outline"][0].get_radius() == 1.2
    # a maximum on the grid's edge is called so
    R2 = 0.99 - 0.001 * (X - 4.0) ** 2
    (mx2,) = [ln for ln in figures.reliability_map(x, y, R2).axes[0].lines if ln.get_gid() == "Rmax"]
    assert "grid's edge" in mx2.get_label()


def test_reliability_surface_leaves_unreachable_cells_out():
    x, y, R = _grid()
    fig = figures.reliability_surface(x, y, R)
    ax = fig.axes[0]
    assert ax.name == "3d"
    (un,) = [c for c in ax.collections if c.get_gid() == "unreachable"]
    assert len(un.get_offsets()) == int(np.isnan(R).sum())
    assert "unreachable" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert ax.get_xlabel() == "θ2 (deg)" and ax.get_ylabel() == "θ3 (deg)"


# ----------------------------------------------------------------------------- convergence
def test_convergence_lines_are_the_history():
    h = tuple((n, 0.95 + 0.3 / n, 0.95 - 1 / math.sqrt(n), 0.95 + 1 / math.sqrt(n)) for n in (100, 1000, 10000))
    res = [{"method": "mc", "reliability": 0.95, "ci": h[-1][2:], "history": h},
           {"method": "analytic", "reliability": 0.951, "ci": None}]
    fig = figures.convergence(res)
    ax, ax2 = fig.axes[:2]
    (ln,) = [ln for ln in ax.lines if ln.get_gid() == "history:mc"]
    H = np.array(h)
    assert np.allclose(ln.get_xdata(), H[:, 0]) and np.allclose(ln.get_ydata(), H[:, 1])
    assert ax.get_xscale() == "log" and ax2.get_yscale() == "log"
    assert np.allclose(ax2.lines[0].get_ydata(), 0.5 * (H[:, 3] - H[:, 2]))
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == pytest.approx(H[:, 2].min()) and band[:, 1].max() == pytest.approx(H[:, 3].max())
    (ref,) = [x for x in ax.lines if (x.get_gid() or "").startswith("reference:")]
    assert np.allclose(ref.get_ydata(), 0.951)
    assert ax.get_legend() is None and len(fig.legends) == 1  # the legend below the panels, not over a curve


def test_convergence_colours_per_target_and_relative_axis():
    h = {t: tuple((n, r0 + 0.1 / n, r0 - 1 / math.sqrt(n), r0 + 1 / math.sqrt(n)) for n in (100, 1000, 10000))
         for t, r0 in (("A", 0.95), ("B", 0.90))}
    res = [{"target": t, "method": "mc", "reliability": h[t][-1][1], "ci": h[t][-1][2:], "history": h[t]}
           for t in ("A", "B")]
    res += [{"target": "A", "method": "analytic", "reliability": 0.951, "ci": None},
            {"target": "B", "method": "analytic", "reliability": 0.899, "ci": None}]
    fig = figures.convergence(res)
    ax, ax2 = fig.axes[:2]
    for t, r0 in (("A", 0.951), ("B", 0.899)):
        (ln,) = [x for x in ax.lines if x.get_gid() == f"history:{t}:mc"]
        (ref,) = [x for x in ax.lines if x.get_gid() == f"reference:{t}"]
        assert ln.get_color() == ref.get_color()  # the reference in its own curve's colour
        H = np.array(h[t])
        assert np.allclose(ln.get_ydata(), (H[:, 1] - r0) * 1e3)  # R - R_analytic, x 1e3
        assert np.allclose(ref.get_ydata(), 0.0)
    assert ax.get_ylabel() == "R − R_analytic (×10⁻³)"
    (guide,) = [x for x in ax2.lines if x.get_linestyle() == ":"]
    assert guide.get_zorder() < min(x.get_zorder() for x in ax2.lines if x is not guide)
    n, w = guide.get_xdata(), guide.get_ydata()
    assert np.allclose(w * np.sqrt(n), w[0] * np.sqrt(n[0]))  # slope -1/2


# ----------------------------------------------------------------------------- importance
def test_importance_bars_are_the_shares_sorted():
    imp = {"names": ("a_1", "theta_1", "theta_2", "d_4"),
           "position": np.array([0.1, 0.6, 0.35, -0.05]),
           "orientation": np.array([0.0, 0.5, 0.5, 0.0])}
    fig = figures.importance_factors(imp, top=3)
    axp, axo = fig.axes
    bars = [p for p in axp.patches]
    assert [b.get_width() for b in bars] == pytest.approx([10.0, 35.0, 60.0])  # top 3 by magnitude, largest on top
    assert [t.get_text() for t in axp.get_yticklabels()] == ["a_1", "theta_2", "theta_1"]
    assert axp.get_xlabel() == "share of position variance (%)"
    figures.importance_factors({"x": 0.7, "y": -0.2})  # plain mapping: one panel, a negative share
    with pytest.raises(KinrelError):
        figures.importance_factors({"names": ("a",), "position": np.zeros(1)})


# ----------------------------------------------------------------------------- measurement
def test_measured_vs_model_ellipses():
    M = _cov3()
    X = np.random.default_rng(5).multivariate_normal([1e-4, 0, 0], 1.3 * M, 60)
    ax = figures.measured_vs_model(X, M, plane="xz").axes[0]
    (em,) = _patches(ax, "ellipse:measured")
    (ed,) = _patches(ax, "ellipse:model")
    S = np.cov(X[:, [0, 2]], rowvar=False) * 1e6
    w = np.linalg.eigvalsh(S)
    assert em.width == pytest.approx(2 * math.sqrt(CHI2_2_95 * w[1]))
    assert em.center == pytest.approx(tuple(X[:, [0, 2]].mean(axis=0) * 1e3))
    wm = np.linalg.eigvalsh(M[np.ix_([0, 2], [0, 2])] * 1e6)
    assert ed.height == pytest.approx(2 * math.sqrt(CHI2_2_95 * wm[0]))
    assert ed.center == pytest.approx((0.0, 0.0))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "measured mean" not in labels  # it sits on the nominal by construction
    assert not [c for c in ax.child_axes if c.get_gid() == "inset"]  # comparable spreads: no inset


def test_measured_vs_model_inset_when_scales_differ():
    M = _cov3()
    X = np.random.default_rng(5).multivariate_normal(np.zeros(3), 1e-4 * M, 60)  # sigma 100 x smaller
    assert figures.sigma_ratio(X, M) == pytest.approx(
        math.sqrt(np.linalg.eigvalsh(M).max() / np.linalg.eigvalsh(np.cov(X, rowvar=False)).max()))
    assert figures.sigma_ratio(X, M) > 50
    ax = figures.measured_vs_model(X, M).axes[0]
    (ins,) = [c for c in ax.child_axes if c.get_gid() == "inset"]
    lo, hi = ins.get_xlim()
    assert hi - lo < 0.1 * (ax.get_xlim()[1] - ax.get_xlim()[0])


def test_variance_comparison_bar_heights():
    M = _cov3()
    rng = np.random.default_rng(9)
    Xs = [rng.multivariate_normal(np.zeros(3), M, 40), rng.multivariate_normal(np.zeros(3), 2 * M, 30)]
    fig = figures.variance_comparison(Xs, [M, 2 * M], ["compact", "extended"])
    assert len(fig.axes) == 3
    for a, ax in enumerate(fig.axes):
        model = [p.get_height() for p in ax.patches if p.get_gid() == f"model:{'xyz'[a]}"]
        meas = [p.get_height() for p in ax.patches if p.get_gid() == f"measured:{'xyz'[a]}"]
        assert model == pytest.approx([M[a, a] * 1e6, 2 * M[a, a] * 1e6])
        assert meas == pytest.approx([np.var(X[:, a], ddof=1) * 1e6 for X in Xs])
        assert ax.get_ylabel() == "variance (mm²)" and ax.get_yscale() == "log"
    with pytest.raises(KinrelError):
        figures.variance_comparison(Xs, [M])


# ----------------------------------------------------------------------------- lifetime
def test_failure_curve_draws_the_data():
    t = np.array([100.0, 400.0, 900.0, 1500.0])
    grid = np.linspace(20.0, 2000.0, 100)
    data = NHPPPlotData(t, np.arange(1, 5), grid, 0.01 * grid**0.8, 0.008 * grid**-0.2,
                        np.linspace(0, 2000, 5), np.array([2, 1, 1, 0]) / 500.0)
    fig = figures.failure_curve(data)
    ax = fig.axes[0]
    (obs,) = [ln for ln in ax.lines if ln.get_gid() == "observed"]
    assert np.allclose(obs.get_xdata(), [0, 100, 400, 900, 1500, 2000])  # flat to the end of observation
    assert np.allclose(obs.get_ydata(), [0, 1, 2, 3, 4, 4])
    (fit,) = [ln for ln in ax.lines if ln.get_gid() == "fitted"]
    assert np.allclose(fit.get_xdata(), grid) and np.allclose(fit.get_ydata(), 0.01 * grid**0.8)
    assert ax.get_xlabel() == "operating time (h)"
    assert fig.axes[1].get_ylabel() == "failures per 1000 h"


def test_failure_curve_verdict_interval_and_bins_that_do_not_end_empty():
    from kinrel.lifetime import fit_power_law, laplace_test, nhpp_plot_data

    t = np.array([300.0, 900.0, 1400.0, 2200.0, 2600.0, 3100.0, 3500.0, 3600.0])
    fit = fit_power_law(t, end_time=5000.0)
    trend = laplace_test(t, end_time=5000.0)
    fig = figures.failure_curve(nhpp_plot_data(t, fit), fit=fit, trend=trend)
    ax, ax2 = fig.axes[:2]
    (verdict,) = [x for x in ax.texts if x.get_gid() == "verdict"]
    assert f"p = {trend.p_value:.2f}" in verdict.get_text()
    assert ("HPP" in verdict.get_text()) == (trend.p_value >= 0.05)
    (fitted,) = [ln for ln in ax.lines if ln.get_gid() == "fitted"]
    lo, hi = fit.beta_ci
    assert f"[{lo:.2f}, {hi:.2f}]" in fitted.get_label()
    # equal-count bins: the last bin ends at T = 5000 h and is not empty (a fixed-width one, 4200-5000 h, is)
    edges, rate = figures.equal_count_bins(t, 5000.0, 4)
    assert edges[0] == 0 and edges[-1] == 5000.0 and np.all(rate > 0)
    counts = rate * np.diff(edges)
    assert counts.sum() == pytest.approx(t.size)
    assert np.allclose(edges[1:-1], [900.0, 2200.0, 3100.0])  # every 2nd failure
    assert np.histogram(t, bins=np.linspace(0, 5000, 7))[0][-1] == 0


def test_reliability_over_time_calibrations_and_r_min():
    t = np.linspace(0, 10000, 50)
    r = 0.99 - 1e-6 * t
    ax = figures.reliability_over_time(t, r, calibrations=[3000.0, 7000.0], r_min=0.985).axes[0]
    cal = [ln for ln in ax.lines if ln.get_gid() == "calibration"]
    assert sorted(ln.get_xdata()[0] for ln in cal) == [3000.0, 7000.0]
    (rm,) = [ln for ln in ax.lines if ln.get_gid() == "r_min"]
    assert rm.get_ydata()[0] == 0.985
    (rt,) = [ln for ln in ax.lines if ln.get_gid() == "R(t)"]
    assert np.allclose(rt.get_ydata(), r)


def test_reliability_forecasts_every_target_with_band_and_own_calibrations():
    t = np.linspace(0, 10000, 50)
    curves = [{"name": "a", "times": t, "reliability": 0.99 - 1e-6 * t, "lower": 0.985 - 1e-6 * t,
               "upper": 0.995 - 1e-6 * t, "calibrations": (4000.0,)},
              {"name": "b", "times": t, "reliability": 0.97 - 1e-6 * t, "calibrations": ()}]
    fig = figures.reliability_forecasts(curves, r_min=0.95)
    ax = fig.axes[0]
    for c in curves:
        (ln,) = [x for x in ax.lines if x.get_gid() == f"R(t):{c['name']}"]
        assert np.allclose(ln.get_ydata(), c["reliability"])
    (band,) = [x for x in ax.collections if x.get_gid() == "band:a"]
    v = band.get_paths()[0].vertices
    assert v[:, 1].min() == pytest.approx(0.975) and v[:, 1].max() == pytest.approx(0.995)
    (cal,) = [x for x in ax.lines if x.get_gid() == "calibration:a"]
    assert cal.get_xdata()[0] == 4000.0 and cal.get_color() == [x for x in ax.lines if x.get_gid() == "R(t):a"][0].get_color()
    assert not [x for x in ax.lines if x.get_gid() == "calibration:b"]


def test_pose_cloud_panel_one_scale_r_labels_and_outside_samples():
    cov = _cov3()
    A, B = _gaussian(cov, 500, 1), 3.0 * _gaussian(cov, 500, 2)
    ins = np.ones(500, bool)
    ins[:37] = False
    fig = figures.pose_cloud_panel([{"name": "a", "samples": A, "inside": ins, "reliability": 0.9},
                                    {"name": "b", "samples": B, "reliability": 0.5}],
                                   domain=dom.Sphere(1e-3), planes=("xy", "yz"))
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    assert len(axes) == 4
    assert axes[0].get_xlim() == axes[1].get_xlim() and axes[0].get_ylim() == axes[1].get_ylim()  # one scale per row
    assert axes[2].get_xlim() == axes[3].get_xlim()
    lim = max(np.abs(B[:, :2]).max(), np.abs(A[:, :2]).max()) * 1e3
    assert axes[0].get_xlim()[1] - axes[0].get_xlim()[0] >= 2 * 0.9 * lim * 0.5
    labels = [[t.get_text() for t in a.texts if t.get_gid() == "R-label"] for a in axes]
    assert labels == [["R = 0.9000"], ["R = 0.5000"], ["R = 0.9000"], ["R = 0.5000"]]
    (out,) = [c for c in axes[0].collections if c.get_gid() == "outside"]
    assert np.allclose(out.get_offsets(), A[:37, :2] * 1e3)
    assert len([a for a in fig.axes if a.get_label() == "<colorbar>"]) == 1 and len(fig.legends) == 1


# ----------------------------------------------------------------------------- output
def test_save_png_and_svg(tmp_path):
    fig = figures.pose_cloud(_gaussian(_cov3(), 300), cov=_cov3(), domain=dom.Sphere(1e-3))
    paths = figures.save_figure(fig, tmp_path / "sub" / "cloud.png", dpi=60)
    assert [p.suffix for p in paths] == [".png", ".svg"]
    png = paths[0].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(paths[0])
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 0.01
    root = ET.parse(paths[1]).getroot()
    assert root.tag.endswith("svg")
    assert "tool x deviation (mm)" in paths[1].read_text()  # fonts as text
    assert figures.figure_png(fig, dpi=40)[:4] == b"\x89PNG"
    assert figures.figure_svg(fig).lstrip().startswith("<?xml")
