"""Redundant arms (self-motion) and free tool axes: the 7-DOF catalogue arms, the searches, maps, paths, CLI.

References used here, independent of the code under test:

* the makers' URDFs (example-robot-data, in the shared datasets) multiplied out with
  SciPy's ``Rotation`` — for the Panda and xArm7 modified-DH tables;
* a NumPy modified-DH product and SciPy ``least_squares`` from random starts — every
  solution of a pose it finds must lie on a traced self-motion component, and none may be
  more reliable than the optimum the search reports;
* exact-kinematics Monte Carlo (``estimate(..., "mc")``) at the default and at the chosen
  configuration — the documented gains of ``best`` on the Panda and the xArm7;
* per-angle inverse kinematics (``kinrel.geometry.ik``, every branch) and per-configuration
  ``estimate(..., "analytic")`` on a fine grid of tool angles — the free-axis optimum.
"""
import json
import math
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import kinrel.domains as dm
from conftest import SharedPath
from kinrel._core.validation import KinrelError
from kinrel.geometry.inverse import ik
from kinrel.geometry.kinematics import fk, singularity_distances
from kinrel.geometry.robots import get_robot
from kinrel.geometry.rotations import make_transform, roty
from kinrel.reliability import Problem, estimate
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace import evaluate_configurations, paths, plane_map, trajectory_reliability
from kinrel.workspace.redundancy import optimise_redundancy, project, rotate_tool, self_motion
from kinrel.workspace.selection import free_axis_search, rank_branches

ROOT = pathlib.Path(__file__).resolve().parents[1]
URDF = SharedPath("datasets", "urdf")  # shared data beside the repository
DEG = math.pi / 180

#: The documented poses of docs/maps.md (joints in deg): the "ready" pose and the
#: configurations nearest to it of a low pick and of a pose to the side.
POSES = {
    "franka_panda": {"ready": [0, -45, 0, -135, 0, 90, 45],
                     "pick_low": [4.1, 21.8, 12.0, -140.8, -14.2, 161.7, 73.7],
                     "side": [21.5, -14.3, 41.8, -143.5, 12.8, 132.0, 53.8]},
    "xarm7": {"ready": [0, 0, 0, 90, 0, 90, 0],
              "pick_low": [8.6, 24.7, 9.3, 52.6, -8.2, 28.4, 24.3],
              "side": [26.2, -3.2, 36.7, 55.6, 2.2, 58.2, 61.7]},
}


def _domain():
    """Peg insertion: 0.2 mm radially, +-0.2 mm axially; +-3 deg W, P, R (a single-block domain)."""
    return dm.Product(dm.Cylinder(radius=0.2e-3, height=0.4e-3, axis="tool_z"),
                      dm.AngleBox(delta=np.radians([3, 3, 3]), convention="wpr", mode="deviation"))


def _errors(model):
    return ErrorModel.from_spec(model, groups={"manufacturing": 2e-5, "misalignment": 0.005 * DEG,
                                               "encoder": 0.005 * DEG})


def _arm(name):
    """The catalogue arm with a 100 mm peg along the flange z axis."""
    m = get_robot(name)
    return m.with_tool(m.tool @ make_transform(np.eye(3), [0, 0, 0.1]))


# ------------------------------------------------------------------ independent kinematics
def _mdh_fk(model, q):
    """Plain NumPy modified-DH product Rx(alpha) Tx(a) Rz(theta) Tz(d), then the tool; q (m, n)."""
    q = np.atleast_2d(q)
    T = np.broadcast_to(np.asarray(model.base), (q.shape[0], 4, 4)).copy()
    for i in range(model.n):
        al, a, d = model.alpha[i], model.a[i], model.d[i]
        th = q[:, i] + model.offset[i]
        A = np.zeros((q.shape[0], 4, 4))
        c, s = np.cos(th), np.sin(th)
        ca, sa = math.cos(al), math.sin(al)
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 3] = c, -s, a
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = s * ca, c * ca, -sa, -sa * d
        A[:, 2, 0], A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = s * sa, c * sa, ca, ca * d
        A[:, 3, 3] = 1
        T = T @ A
    return T @ np.asarray(model.tool)


def _urdf_chain(path, tip, snap=False):
    """The joints from the root to ``tip`` of a URDF: (origin 4x4, axis or None) each."""
    root = ET.parse(path).getroot()
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain, link = [], tip
    while link in by_child:
        j = by_child[link]
        o = j.find("origin")
        xyz = [float(v) for v in o.get("xyz").split()]
        rpy = np.array([float(v) for v in o.get("rpy").split()])
        if snap:  # UFACTORY's URDF writes pi/2 as 1.5708
            k = np.round(rpy / (np.pi / 2))
            rpy = np.where(np.abs(rpy - k * np.pi / 2) < 1e-4, k * np.pi / 2, rpy)
        O = make_transform(Rotation.from_euler("xyz", rpy).as_matrix(), xyz)
        ax = None if j.get("type") == "fixed" else np.array([float(v) for v in j.find("axis").get("xyz").split()])
        chain.append((O, ax))
        link = j.find("parent").get("link")
    return chain[::-1]


def _urdf_fk(chain, q):
    T = np.eye(4)
    k = 0
    for O, ax in chain:
        T = T @ O
        if ax is not None:
            T = T @ make_transform(Rotation.from_rotvec(ax * q[k]).as_matrix())
            k += 1
    return T


@pytest.mark.parametrize("name, file, tip, snap", [("franka_panda", "panda.urdf", "panda_link8", False),
                                                   ("xarm7", "xarm7.urdf", "link_eef", True)])
def test_catalogue_7dof_matches_makers_urdf(name, file, tip, snap):
    m = get_robot(name)
    chain = _urdf_chain(URDF / file, tip, snap)
    assert sum(ax is not None for _, ax in chain) == 7
    rng = np.random.default_rng(1)
    Q = rng.uniform(m.limits[:, 0], m.limits[:, 1], size=(200, 7))
    T = fk(m, Q)
    ref = np.array([_urdf_fk(chain, q) for q in Q])
    np.testing.assert_allclose(T, ref, atol=1e-12)
    np.testing.assert_allclose(_mdh_fk(m, Q), ref, atol=1e-12)
    # the limits are the URDF's (the xArm7's to the datasheet's whole degrees)
    lim = np.array([[float(j.find("limit").get(k)) for k in ("lower", "upper")]
                    for j in ET.parse(URDF / file).getroot().findall("joint") if j.get("type") == "revolute"])[:7]
    np.testing.assert_allclose(m.limits, lim, atol=1e-3)


# ------------------------------------------------------------------ tracing and the search
def _scipy_solutions(model, T, starts, seed, lo, hi):
    """Solutions of FK(q) = T inside [lo, hi] by SciPy least squares from random starts (own FK)."""
    rng = np.random.default_rng(seed)
    Rt = Rotation.from_matrix(T[:3, :3])

    def res(q):
        F = _mdh_fk(model, q[None])[0]
        return np.concatenate([F[:3, 3] - T[:3, 3], (Rotation.from_matrix(F[:3, :3]) * Rt.inv()).as_rotvec()])

    out = []
    for q0 in rng.uniform(lo, hi, size=(starts, model.n)):
        r = least_squares(res, q0, bounds=(lo, hi), xtol=1e-13, ftol=1e-13, gtol=1e-13, max_nfev=400)
        if np.linalg.norm(res(r.x)) < 1e-10:
            out.append(r.x)
    return np.array(out)


def _wrapped_distance(C, x):
    return np.min(np.linalg.norm((C - x + np.pi) % (2 * np.pi) - np.pi, axis=1))


@pytest.mark.parametrize("name", ["franka_panda", "xarm7"])
def test_self_motion_samples_reach_the_pose_and_follow_the_null_space(name):
    m = _arm(name)
    q0 = np.radians(POSES[name]["side"])
    T = fk(m, q0)
    sm = self_motion(m, T, q0, step=3 * DEG)
    assert sm.q.shape[0] > 20 and sm.angle is None
    np.testing.assert_allclose(fk(m, sm.q), np.broadcast_to(T, (sm.q.shape[0], 4, 4)), atol=1e-10)
    assert m.within_limits(sm.q).all()
    steps = np.linalg.norm(np.diff(sm.q, axis=0), axis=1)
    assert steps.max() <= 3 * DEG * (1 + 1e-9) and np.allclose(np.diff(sm.arc), steps)
    # consecutive samples move along the null space of the Jacobian (the pose stays to first order)
    J = np.array([np.asarray(_jac(m, q)) for q in sm.q[:-1]])
    motion = np.einsum("kij,kj->ki", J, np.diff(sm.q, axis=0))
    assert np.linalg.norm(motion, axis=1).max() < 0.05 * steps.max()
    assert all(e in ("closed", "limit", "singular", "max_points") for e in sm.ends)


def _jac(m, q):
    from kinrel.geometry.kinematics import jacobian

    return jacobian(m, q)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["franka_panda", "xarm7"])
def test_search_covers_every_solution_and_none_beats_its_optimum(name):
    m = _arm(name)
    errors, dom = _errors(m), _domain()
    q0 = np.radians(POSES[name]["pick_low"])
    T = fk(m, q0)
    margin = 5 * DEG
    res = optimise_redundancy(errors, dom, T, q_default=q0, limit_margin=margin)
    lo, hi = m.limits[:, 0] + margin, m.limits[:, 1] - margin
    sols = _scipy_solutions(m, T, 60, 7, lo, hi)
    assert len(sols) >= 20
    curves = [c.q for c in res.curves]
    for s in sols:  # every independent solution lies on a traced component
        assert min(_wrapped_distance(C, s) for C in curves) < 2 * res.curves[0].step
    ok = singularity_distances(m, sols).sigma_min >= 0.02
    R = evaluate_configurations(errors, dom, sols[ok], singularities=False, parts=False)["reliability"]
    assert R.max() <= res.best.reliability + 1e-9
    assert res.best.reliability >= res.default_reliability and res.gain == pytest.approx(
        res.best.reliability - res.default_reliability, abs=1e-15)
    # the optimum reaches the pose, inside the limits less the margin, away from singularities
    np.testing.assert_allclose(fk(m, res.best.q), T, atol=1e-9)
    assert np.all(res.best.q >= lo - 1e-9) and np.all(res.best.q <= hi + 1e-9) and res.best.sigma_min >= 0.02


@pytest.mark.parametrize("name", ["franka_panda", "xarm7"])
@pytest.mark.parametrize("pose", ["ready", "pick_low", "side"])
def test_documented_gain_checked_by_exact_monte_carlo(name, pose):
    """The gain of the most reliable self-motion point over the documented configuration (docs/maps.md).

    The six cases make 24 interval checks: each interval is at 99.8 % (Bonferroni for the family
    at 95 %), so one seed does not decide whether a sound sampler passes."""
    m = _arm(name)
    errors, dom = _errors(m), _domain()
    q0 = np.radians(POSES[name][pose])
    T = fk(m, q0)
    res = optimise_redundancy(errors, dom, T, q_default=q0)
    mc = {}
    for key, q in (("default", q0), ("best", res.best.q)):
        r = estimate(Problem(errors, q, dom, key), "mc", ci_half_width=3e-3, confidence=0.998, seed=11)
        a = estimate(Problem(errors, q, dom, key), "analytic")
        assert abs(r.reliability - a.reliability) <= r.half_width + a.details["error_estimate"], key
        mc[key] = r
    gain = mc["best"].reliability - mc["default"].reliability
    assert gain > mc["best"].half_width + mc["default"].half_width  # significant
    assert abs(gain - res.gain) <= mc["best"].half_width + mc["default"].half_width


def test_redundant_arm_with_a_free_axis_searches_the_two_dimensional_family():
    m = _arm("franka_panda")
    errors, dom = _errors(m), _domain()
    q0 = np.radians(POSES["franka_panda"]["side"])
    T = fk(m, q0)
    fixed = optimise_redundancy(errors, dom, T, q_default=q0)
    free = optimise_redundancy(errors, dom, T, q_default=q0, free_axis="tool_z")
    assert free.dimension == 2 and fixed.dimension == 1
    assert free.best.reliability >= fixed.best.reliability - 1e-6  # angle 0 is one of the traced angles
    np.testing.assert_allclose(fk(m, free.best.q), rotate_tool(T, free.best.angle), atol=1e-9)
    assert free.default_reliability == pytest.approx(fixed.default_reliability, abs=1e-12)
    assert optimise_redundancy(errors, dom, T).gain is None  # no default, no gain


def test_search_refuses_a_pose_without_redundancy_and_bad_options():
    m = get_robot("fanuc_lrmate200id7l")
    errors = _errors(m)
    T = fk(m, m.configuration("medium"))
    with pytest.raises(KinrelError, match="finitely many IK solutions"):
        optimise_redundancy(errors, _domain(), T)
    p = _arm("franka_panda")
    Tp = fk(p, p.configuration("ready"))
    with pytest.raises(KinrelError, match="free_axis: expected one of"):
        optimise_redundancy(_errors(p), _domain(), Tp, free_axis="tool_x")
    with pytest.raises(KinrelError, match="step"):
        self_motion(p, Tp, p.configuration("ready"), step=1.0)
    with pytest.raises(KinrelError, match="does not reach the pose"):
        self_motion(p, Tp, np.radians(POSES["franka_panda"]["side"]))
    with pytest.raises(KinrelError, match="2-dimensional"):
        self_motion(p, Tp, p.configuration("ready"), free_axis="tool_z")


# ------------------------------------------------------------------ free tool axis (6 joints)
def _drill():
    """FANUC 7L with a drill mounted at 90 deg: its axis (tool z) across the J6 axis, tip 80 mm out."""
    m = get_robot("fanuc_lrmate200id7l")
    m = m.with_tool(m.tool @ make_transform(roty(np.pi / 2), [0.0, 0.0, 0.08]))
    e = ErrorModel.from_spec(m, groups={"manufacturing": 2e-5, "misalignment": 0.01 * DEG, "encoder": 0.01 * DEG})
    return m, e


def test_free_axis_optimum_beats_a_fine_grid_of_per_angle_ik():
    m, errors = _drill()
    dom = _domain()
    T = fk(m, np.radians([0, 25, 0, 0, -90, 0]))
    fa = free_axis_search(errors, dom, T[None])
    _, a_best, r_best, b = fa.best()
    assert b[0] >= 0
    grid = np.radians(np.arange(-180, 180, 1.0))
    best_grid, err = -1.0, 0.0
    for a in grid:  # every branch of the library's closed form at each angle, R estimated directly
        sols = ik(m, rotate_tool(T, a))
        for q in sols.q:
            r = estimate(Problem(errors, q, dom), "analytic")
            if r.reliability > best_grid:
                best_grid, err = r.reliability, r.details["error_estimate"]
    assert r_best[0] >= best_grid - err - 1e-12
    # the chosen configuration reaches the turned pose
    np.testing.assert_allclose(fk(m, fa.best()[0][0]), rotate_tool(T, a_best[0]), atol=1e-9)
    # the vectorised grid values equal direct per-configuration estimates
    for g in (0, 7, 20, 33):
        a = fa.grid[g]
        for col, lab in enumerate(fa.labels):
            if np.isfinite(fa.grid_reliability[0, g, col]):
                sols = ik(m, rotate_tool(T, a))
                q = [q for q, lb in zip(sols.q, sols.branch) if lb == lab][0]
                direct = estimate(Problem(errors, q, dom), "analytic")
                assert fa.grid_reliability[0, g, col] == pytest.approx(direct.reliability, abs=1e-9)


def test_free_axis_analytic_matches_exact_monte_carlo_at_several_angles():
    m, errors = _drill()
    dom = _domain()
    T = fk(m, np.radians([0, 25, 0, 0, -90, 0]))
    fa = free_axis_search(errors, dom, T[None], angles=12, refine=False)
    cols = np.flatnonzero(fa.valid[0])[:2]
    for g in (0, 4, 8):
        for c in cols:
            q = project(m, rotate_tool(T, fa.grid[g]), fa.q[0, c][None])[0][0]
            if not m.within_limits(q) or not np.isfinite(fa.grid_reliability[0, g, c]):
                continue
            q = ik(m, rotate_tool(T, fa.grid[g])).closest(q)
            r = estimate(Problem(errors, q, dom), "mc", ci_half_width=3e-3, seed=5)
            a = evaluate_configurations(errors, dom, q)["reliability"][0]
            assert abs(r.reliability - a) <= r.half_width + 1e-9


def test_free_axis_two_searches_agree_and_beat_the_fixed_angle():
    """Grid + golden-section IK per angle (selection) and tracing of the 1-D family (redundancy) agree."""
    m, errors = _drill()
    dom = _domain()
    T = fk(m, np.radians([0, 25, 0, 0, -90, 0]))
    ranked = rank_branches(errors, dom, T, free_axis="tool_z")
    traced = optimise_redundancy(errors, dom, T, free_axis="tool_z")
    assert traced.best.reliability == pytest.approx(ranked[0].reliability, abs=1e-6)
    fixed = rank_branches(errors, dom, T)
    assert ranked[0].reliability > fixed[0].reliability
    np.testing.assert_allclose(fk(m, ranked[0].q), rotate_tool(T, ranked[0].angle), atol=1e-9)
    assert fixed[0].angle is None and isinstance(ranked[0].angle, float)


def test_free_axis_plane_map_is_never_below_the_fixed_map():
    m, errors = _drill()
    dom = _domain()
    R = make_transform(np.diag([1.0, -1.0, -1.0]))[:3, :3]
    kw = dict(ranges=((-0.15, 0.15), (-0.15, 0.15)), sizes=(4, 4))
    a = plane_map(errors, dom, R, [0.45, 0, 0.2], **kw)
    b = plane_map(errors, dom, R, [0.45, 0, 0.2], free_axis="tool_z", **kw)
    assert a.angle is None and b.angle.shape == (4, 4)
    assert np.all(b.reachable[a.reachable])
    assert np.all(b.reliability[a.reachable] >= a.reliability[a.reachable] - 1e-12)
    q = b.q[b.reachable]
    poses = make_transform(np.broadcast_to(R, (q.shape[0], 3, 3)), b.position[b.reachable])
    np.testing.assert_allclose(fk(m, q), rotate_tool(poses, b.angle[b.reachable]), atol=1e-9)


# ------------------------------------------------------------------ paths
def test_free_axis_path_is_continuous_and_never_below_the_fixed_angle_path(tmp_path):
    m, errors = _drill()
    dom = _domain()
    A = fk(m, np.radians([0, 25, 0, 0, -90, 0]))
    B = A.copy()
    B[:3, 3] += [0.0, 0.2, -0.1]
    P = paths.make_path(np.array([A, B]), points=15)
    fixed = paths.choose_branches(errors, dom, P)
    free = paths.choose_branches(errors, dom, P, free_axis="tool_z")
    assert free.min_reliability >= fixed.min_reliability - 1e-12  # angle 0 is on the grid: a superset
    assert np.abs(np.diff(free.q, axis=0)).max() <= free.max_step + 1e-12
    np.testing.assert_allclose(fk(m, free.q), rotate_tool(P, free.angle), atol=1e-9)
    res = trajectory_reliability(errors, dom, P, free_axis="tool_z", operation=False)
    assert res.path.angle is not None
    res.to_csv(tmp_path / "t.csv")
    header = (tmp_path / "t.csv").read_text().splitlines()[1].split(",")
    assert header[8] == "angle_rad"


def _default_path(m, P, q0):
    """The continuation a controller would do: each point's configuration nearest the previous one."""
    out = [q0]
    for T in P[1:]:
        q, _, ok = project(m, T, out[-1][None])
        assert ok[0]
        out.append(q[0])
    return np.array(out)


def test_redundant_path_chooses_the_self_motion_continuously():
    m = _arm("franka_panda")
    errors, dom = _errors(m), _domain()
    qa, qb = np.radians(POSES["franka_panda"]["side"]), np.radians(POSES["franka_panda"]["pick_low"])
    P = paths.make_path(np.array([fk(m, qa), fk(m, qb)]), points=20)
    bp = paths.choose_branches(errors, dom, P)
    np.testing.assert_allclose(fk(m, bp.q), P, atol=1e-9)
    assert np.abs(np.diff(bp.q, axis=0)).max() <= bp.max_step + 1e-12 and m.within_limits(bp.q).all()
    assert all(b.startswith("self-motion") for b in bp.branch)
    base = _default_path(m, P, qa)
    r_base = evaluate_configurations(errors, dom, base)["reliability"]
    assert bp.min_reliability > r_base.min()
    # starting from the taught configuration: the first point is it
    held = paths.choose_branches(errors, dom, P, q_start=qa)
    np.testing.assert_allclose(held.q[0], qa, atol=1e-6)
    with pytest.raises(KinrelError, match="2-dimensional family"):
        paths.choose_branches(errors, dom, P, free_axis="tool_z")


# ------------------------------------------------------------------ study files and the CLI
def _cli(argv, capsys):
    from kinrel.cli import main

    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_best_on_the_panda_example(capsys, tmp_path):
    ex = str(ROOT / "examples" / "franka_panda_self_motion.toml")
    rc, out, err = _cli(["best", ex, "--target", "side", "--json", "--out", str(tmp_path / "b.csv")], capsys)
    assert rc == 0, err
    d = json.loads(out)["targets"][0]
    assert d["family"] == "self-motion" and d["gain_over_target"] > 0
    assert d["target_configuration"]["reliability"] + d["gain_over_target"] == pytest.approx(
        d["branches"][0]["reliability"], abs=1e-12)
    rows = (tmp_path / "b.csv").read_text().splitlines()
    assert rows[0].split(",")[-1] == "angle_rad" and len(rows) == 1 + len(d["branches"])
    rc, out, err = _cli(["best", ex, "--target", "ready"], capsys)
    assert rc == 0 and "self-motion components" in out and "gain +" in out
    rc, out, err = _cli(["best", ex, "--min-sigma", "-1"], capsys)
    assert rc == 2 and "kinrel: error: --min-sigma" in err


def test_study_free_axis_option(tmp_path, capsys):
    text = (ROOT / "examples" / "fanuc_lrmate200id7l_insertion.toml").read_text(encoding="utf-8")
    text = text.replace('[tool]                           # gripper with the peg, relative to the faceplate (UTOOL 0)\n'
                        'position_mm = [0, 0, 100]\nwpr_deg = [0, 0, 0]',
                        '[tool]\nposition_mm = [0, 0, 80]\nwpr_deg = [0, 90, 0]')
    text = text.replace('name = "medium"                  # wrist 0.66 m out, elbow 60 deg from stretched',
                        'name = "medium"\nfree_axis = "tool_z"')
    p = tmp_path / "drill.toml"
    p.write_text(text.split("[degradation]")[0], encoding="utf-8")
    rc, out, err = _cli(["best", str(p), "--target", "medium", "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)["targets"][0]
    assert d["free_axis"] == "tool_z" and d["family"] == "free axis" and d["gain_over_target"] >= 0
    assert all(b["angle"] is not None for b in d["branches"])
    p.write_text(text.split("[degradation]")[0].replace('free_axis = "tool_z"', 'free_axis = "z"'), encoding="utf-8")
    rc, out, err = _cli(["best", str(p)], capsys)
    assert rc == 2 and "targets.medium.free_axis" in err and "\n" not in err.strip()


def test_drill_example_best_map_and_trajectory(capsys):
    ex = str(ROOT / "examples" / "fanuc_lrmate200id7l_drill.toml")
    rc, out, err = _cli(["best", ex, "--json"], capsys)
    assert rc == 0, err
    for d in json.loads(out)["targets"]:
        assert d["family"] == "free axis" and d["gain_over_target"] > 0
    rc, out, err = _cli(["map", ex, "--size", "3", "3", "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)
    assert d["reachable"] == 9 and d["metadata"]["free_axis"] == "tool_z" and d["best"]["angle"] is not None
    rc, out, err = _cli(["trajectory", ex, "--points", "6", "--no-operation", "--json"], capsys)
    assert rc == 0, err
    assert len(json.loads(out)["per_point"]["reliability"]) == 6
