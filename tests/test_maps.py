"""Reliability maps and configuration selection (kinrel.workspace maps/batch/selection, kinrel map / best)."""
import json
import math
import warnings

import numpy as np
import pytest

from kinrel._core.validation import KinrelError
from kinrel.geometry.inverse import ik
from kinrel.geometry.kinematics import condition_number, fk, singularity_distances
from kinrel.geometry.rotations import make_transform, wpr_to_matrix
from kinrel.reliability import Problem, estimate
from kinrel.uncertainty.propagation import propagate
from kinrel.workspace import batch, maps, selection

EX = "examples/fanuc_lrmate200id7l_insertion.toml"
DEG = math.pi / 180


def _cli(argv, capsys):
    import kinrel.cli as c

    old = c._COMMANDS
    c._COMMANDS = tuple(old) + tuple(n for n in ("map", "best", "trajectory") if n not in old)
    try:
        rc = c.main(argv)
    finally:
        c._COMMANDS = old
    out = capsys.readouterr()
    return rc, out.out, out.err


# ------------------------------------------------------------------ analytic joint map
def test_joint_map_matches_per_cell_estimates(study):
    q = study.target("medium").q
    m = maps.joint_map(study.errors, study.tolerance, q, (2, 3), ((-40 * DEG, 80 * DEG), (-50 * DEG, 60 * DEG)), (4, 5))
    assert m.shape == (4, 5) and m.axis_names == ("J2", "J3")
    for i in range(4):
        for j in range(5):
            qq = q.copy()
            qq[1], qq[2] = m.axes[0][i], m.axes[1][j]
            assert np.array_equal(m.q[i, j], qq)
            assert m.reachable[i, j] == study.model.within_limits(qq)
            if not m.reachable[i, j]:
                assert np.isnan(m.reliability[i, j])
                continue
            r = estimate(Problem(study.errors, qq, study.tolerance), "analytic")
            assert m.reliability[i, j] == pytest.approx(r.reliability, abs=1e-12)
            assert m.position_reliability[i, j] == pytest.approx(r.position_reliability, abs=1e-12)
            assert m.orientation_reliability[i, j] == pytest.approx(r.orientation_reliability, abs=1e-12)
            assert m.failure_probability[i, j] == pytest.approx(r.failure_probability, rel=1e-9, abs=1e-15)
            d = propagate(study.errors, qq)
            w = np.linalg.eigvalsh(d.position_cov)
            assert m.position_sigma_max[i, j] == pytest.approx(math.sqrt(w[-1]), rel=1e-12)
            np.testing.assert_allclose(m.position_sigma[i, j], np.sqrt(np.diag(d.position_cov)), rtol=1e-12)
            assert m.condition_number[i, j] == pytest.approx(float(condition_number(study.model, qq)), rel=1e-12)
            sd = singularity_distances(study.model, qq)
            assert m.elbow[i, j] == pytest.approx(float(sd.elbow), abs=1e-12)
            lim = "position" if r.position_reliability <= r.orientation_reliability else "orientation"
            assert m.cell(i, j)["limiting"] == lim
    assert np.all(m.samples == 0)


def test_unreachable_cells_are_nan_not_zero(study):
    q = study.target("medium").q
    # J2 from -120 deg (limit -100) to 160 deg (limit 145): the ends are outside the limits
    m = maps.joint_map(study.errors, study.tolerance, q, (2, 5), ((-120 * DEG, 160 * DEG), (-150 * DEG, 150 * DEG)),
                       (8, 7))
    expect = np.array([[study.model.within_limits(m.q[i, j]) for j in range(7)] for i in range(8)])
    lim = study.model.limits
    ok = ((m.axes[0][:, None] >= lim[1, 0]) & (m.axes[0][:, None] <= lim[1, 1])
          & (m.axes[1][None, :] >= lim[4, 0]) & (m.axes[1][None, :] <= lim[4, 1])
          # controller convention: J3_mech = J3 + J2 (REFERENCE.md)
          & (m.axes[0][:, None] + q[2] >= lim[2, 0]) & (m.axes[0][:, None] + q[2] <= lim[2, 1]))
    assert np.array_equal(m.reachable, ok)
    assert np.array_equal(expect, ok)
    assert np.all(np.isnan(m.reliability[~ok])) and np.all(np.isfinite(m.reliability[ok]))
    assert np.all(m.limiting[~ok] == -1)
    assert not np.any(m.reliability[ok] == 0)


def test_bad_map_inputs(study):
    q = study.target("medium").q
    with pytest.raises(KinrelError, match="grid size"):
        maps.joint_map(study.errors, study.tolerance, q, (2, 3), sizes=(0, 5))
    with pytest.raises(KinrelError, match="joint number"):
        maps.joint_map(study.errors, study.tolerance, q, (2, 7), sizes=(3, 3))
    with pytest.raises(KinrelError, match="two different"):
        maps.joint_map(study.errors, study.tolerance, q, (3, 3), sizes=(3, 3))
    with pytest.raises(KinrelError, match="method"):
        maps.joint_map(study.errors, study.tolerance, q, (2, 3), sizes=(3, 3), method="magic")
    with pytest.raises(KinrelError, match="no cell"):
        maps.plane_map(study.errors, study.tolerance, wpr_to_matrix([math.pi, 0, 0]), [0, 0, 3.0],
                       ranges=((-0.5, 0.5), (-0.5, 0.5)), sizes=(4, 4))


def test_csv_and_npz(study, tmp_path):
    import csv

    q = study.target("medium").q
    m = maps.joint_map(study.errors, study.tolerance, q, (2, 3), ((-110 * DEG, 0), (0, 50 * DEG)), (3, 4))
    p = tmp_path / "m.csv"
    m.to_csv(p)
    first = open(p, encoding="utf-8").readline()
    prefix = "# kinrel reliability map: "
    assert first.startswith(prefix)  # a real comment line, not a quoted CSV field
    meta = json.loads(first[len(prefix):])
    assert meta["kind"] == "joints" and meta["metadata"]["grid"] == [3, 4]
    rows = list(csv.reader(open(p)))
    head, body = rows[1], rows[2:]
    assert head == m.csv_columns() and len(body) == 12
    col = {h: k for k, h in enumerate(head)}
    for r in body:
        i, j = int(r[col["i"]]), int(r[col["j"]])
        assert float(r[col["J2_rad"]]) == m.axes[0][i]
        if m.reachable[i, j]:
            assert float(r[col["reliability"]]) == m.reliability[i, j]
        else:
            assert r[col["reliability"]] == "" and r[col["reachable"]] == "0"
    m.to_npz(tmp_path / "m.npz")
    m2 = maps.ReliabilityMap.from_npz(tmp_path / "m.npz")
    for k in m.ARRAYS:
        assert np.array_equal(getattr(m, k), getattr(m2, k), equal_nan=True)
    assert not hasattr(m, "to_netcdf")  # no export that only ever raised; CSV and NPZ are the formats


def test_map_csv_reads_with_pandas(study, tmp_path):
    """``pandas.read_csv(path, comment="#")`` gets the documented columns and every cell (plane map: branch labels)."""
    import pandas as pd
    R = wpr_to_matrix([math.pi, 0, 0])
    m = maps.plane_map(study.errors, study.tolerance, R, [0.0, 0.0, 0.25], ranges=((-0.9, 0.9), (-0.9, 0.9)),
                       sizes=(4, 3))
    m.to_csv(tmp_path / "p.csv")
    df = pd.read_csv(tmp_path / "p.csv", comment="#")
    assert list(df.columns) == m.csv_columns() and len(df) == 12
    np.testing.assert_array_equal(df["reliability"].to_numpy(), m.reliability.ravel())  # NaN where unreachable
    np.testing.assert_array_equal(df["reachable"].to_numpy(), m.reachable.ravel().astype(int))
    reach = m.reachable.ravel()
    assert reach.any() and not reach.all()
    labels = [m.branch_labels[b] for b in m.branch.ravel()[reach]]
    assert df["branch"][reach].tolist() == labels and df["branch"][~reach].isna().all()
    np.testing.assert_array_equal(df[["q1_rad", "q6_rad"]].to_numpy()[reach], m.q.reshape(-1, 6)[reach][:, [0, 5]])


# ------------------------------------------------------------------ Monte-Carlo corrected
def test_cell_kernel_counts_equal_montecarlo_kernel(study):
    from kinrel.reliability import montecarlo
    from kinrel.reliability import montecarlo as K

    Q = np.array([t.q for t in study.targets])
    bc = montecarlo.batch_chain(study.errors, study.tolerance, Q)
    keys = batch.cell_keys(11, np.arange(3))
    blocks = [[c, b * batch.BLOCK, batch.BLOCK] for c in range(3) for b in range(4)]
    got8 = montecarlo.count_cells(bc, keys, blocks, linear=True).reshape(3, 4, 8).sum(axis=1)
    got = got8[:, :3]
    for c in range(3):
        cp = K.compile_errors(Problem(study.errors, Q[c], study.tolerance))
        ref8 = K.count_inside(cp, keys[c], 0, 4 * batch.BLOCK, linear=True).sum(axis=0)
        ref = ref8[:3]
        assert np.array_equal(got[c], ref)
        assert np.array_equal(got8[c], ref8)
        # uneven blocks (not multiples of the lane width), in any order, give the same counts
        cuts = [0, 1000, 1001, 1500, 4000, 4 * batch.BLOCK]
        uneven = [[c, a, b - a] for a, b in zip(cuts[:-1], cuts[1:])][::-1]
        assert np.array_equal(montecarlo.count_cells(bc, keys, uneven, linear=True).sum(axis=0), ref8)
    with pytest.raises(KinrelError, match="keys"):
        montecarlo.count_cells(bc, keys[:2], blocks)
    with pytest.raises(KinrelError, match="cell indices"):
        montecarlo.count_cells(bc, keys, [[3, 0, 1024]])


def test_cv_statistics_against_a_direct_regression_on_the_samples():
    """The count formulas (one home: estimators.cv_statistics, used by maps and by cv) against the
    control-variate regression computed from the 0/1 samples themselves with numpy (ddof=0)."""
    from kinrel.reliability.montecarlo.estimators import cv_statistics, cv_stats
    from kinrel.reliability.montecarlo.stopping import wilson

    z = 1.959963984540054
    cases = [(3600, 3602, 3550, 4096, 0.88), (500, 560, 470, 8192, 0.07), (4000, 4000, 4000, 4096, 0.97),
             (4090, 4096, 4090, 4096, 0.999)]
    for ny, nc, nyc, n, r in cases:
        y = np.zeros(n)
        c = np.zeros(n)
        y[:nyc] = c[:nyc] = 1                            # both inside
        y[nyc:ny] = 1                                    # only the exact pose inside
        c[ny:ny + nc - nyc] = 1                          # only the first-order pose inside
        assert (y.sum(), c.sum(), (y * c).sum()) == (ny, nc, nyc)
        vc = c.var()
        b_ref = np.cov(y, c, ddof=0)[0, 1] / vc if vc > 0 else 0.0
        est_ref = y.mean() - b_ref * (c.mean() - r)
        resid = (y - b_ref * c).var()
        disc = int(np.sum(y != c))
        if disc < 30:  # the documented floor: Wilson upper limit of the discordance rate
            resid = max(resid, wilson(disc, n, 0.95)[1])
        e, hs, b, vrf, d = cv_statistics(ny, nc, nyc, n, r, z)
        assert float(e) == pytest.approx(est_ref, rel=1e-12, abs=1e-15)
        assert float(b) == pytest.approx(b_ref, rel=1e-12, abs=1e-15)
        assert float(hs) == pytest.approx(z * np.sqrt(resid / n), rel=1e-9)
        assert float(vrf) == pytest.approx(y.var() / resid, rel=1e-9) and int(d) == disc
        assert cv_stats(ny, nc, nyc, n, r, z) == pytest.approx((float(e), float(hs), float(b), float(vrf), disc))
    # vectorised: a batch gives the per-case values, shapes kept
    arr = np.array(cases, dtype=float)
    out = cv_statistics(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], z)
    for k, (ny, nc, nyc, n, r) in enumerate(cases):
        one = cv_statistics(ny, nc, nyc, n, r, z)
        assert all(o.shape == (len(cases),) for o in out)
        assert all(float(o[k]) == float(v) for o, v in zip(out, one))


def test_cv_map_agrees_with_per_cell_estimator(study):
    q = study.target("medium").q
    m = maps.joint_map(study.errors, study.tolerance, q, (2, 3), ((20 * DEG, 60 * DEG), (0, 20 * DEG)), (2, 2),
                       method="cv", ci_half_width=1e-3, seed=3)
    assert np.all(m.half_width <= 1e-3) and np.all(m.samples >= 4096)
    for i, j in [(0, 0), (1, 1)]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = estimate(Problem(study.errors, m.q[i, j], study.tolerance), "mc", samples=200_000, seed=9,
                         baselines=False)
        assert abs(m.reliability[i, j] - r.reliability) <= m.half_width[i, j] + r.half_width


# ------------------------------------------------------------------ IK and plane maps
def test_vectorised_ik_matches_closed_form(study):
    model = study.model
    rng = np.random.default_rng(1)
    qs = model.from_mechanical(rng.uniform(model.limits[:, 0] * 0.8, model.limits[:, 1] * 0.8, (12, 6)))
    T = fk(model, qs)
    Q, valid, labels = selection.ik_candidates(model, T)
    for i in range(len(T)):
        sols = ik(model, T[i])
        want = set(sols.branch)
        got = {labels[b] for b in np.flatnonzero(valid[i])}
        assert got == want
        for b in np.flatnonzero(valid[i]):
            ref = sols.q[[k for k, lab in enumerate(sols.branch) if lab == labels[b]]]
            dm = model.to_mechanical(ref) - model.to_mechanical(Q[i, b])
            dm = (dm + np.pi) % (2 * np.pi) - np.pi  # equal up to whole turns
            assert np.min(np.abs(dm).max(axis=1)) < 1e-7


def test_plane_map_takes_most_reliable_branch(study):
    R = wpr_to_matrix([math.pi, 0, 0])
    m = maps.plane_map(study.errors, study.tolerance, R, [0.0, 0.0, 0.25], ranges=((-0.9, 0.9), (-0.9, 0.9)),
                       sizes=(5, 5))
    assert m.reachable.any() and not m.reachable.all()
    assert np.all(np.isnan(m.reliability[~m.reachable]))
    for i, j in zip(*np.nonzero(m.reachable)):
        T = make_transform(R, [m.axes[0][i], m.axes[1][j], 0.25])
        ranked = selection.rank_branches(study.errors, study.tolerance, T)
        assert m.reliability[i, j] == pytest.approx(ranked[0].reliability, abs=1e-12)
        assert m.branch_labels[m.branch[i, j]] in {b.branch for b in ranked
                                                   if abs(b.reliability - ranked[0].reliability) < 1e-12}
    for i, j in zip(*np.nonzero(~m.reachable)):
        with pytest.raises(KinrelError):
            ik(study.model, make_transform(R, [m.axes[0][i], m.axes[1][j], 0.25]))


# ------------------------------------------------------------------ configuration selection
def test_rank_branches(study):
    T = make_transform(wpr_to_matrix([0, -90 * DEG, 0]), [0.45, 0.2, 0.35])
    ranked = selection.rank_branches(study.errors, study.tolerance, T)
    sols = ik(study.model, T)
    assert {b.branch for b in ranked} == set(sols.branch) and len(ranked) >= 2
    r = [b.reliability for b in ranked]
    assert r == sorted(r, reverse=True)
    for b in ranked:
        ref = estimate(Problem(study.errors, b.q, study.tolerance), "analytic").reliability
        assert b.reliability == pytest.approx(ref, abs=1e-12)
        np.testing.assert_allclose(fk(study.model, b.q), T, atol=1e-9)


def test_place_fixture_max_min(study):
    tasks = np.array([make_transform(wpr_to_matrix([math.pi, 0, 0]), p)
                      for p in ([0, 0, 0], [0.08, 0, 0], [0, 0.08, 0])])
    res = selection.place_fixture(study.errors, study.tolerance, tasks, origin=[0.5, 0.0, 0.2],
                             u_range=(-0.25, 0.15), v_range=(-0.3, 0.3), yaw_range=(-math.pi, math.pi), grid=(4, 4, 4),
                             starts=2)
    assert res.min_reliability >= res.grid_best - 1e-12
    # independent check of the objective at the returned placement
    per = [selection.rank_branches(study.errors, study.tolerance, res.fixture @ Tk)[0].reliability for Tk in tasks]
    assert min(per) == pytest.approx(res.min_reliability, abs=1e-12)
    np.testing.assert_allclose(res.reliabilities, per, atol=1e-12)
    # better than the worst grid placement, and within the box
    assert -0.25 <= res.u <= 0.15 and -0.3 <= res.v <= 0.3


def test_region_prescreening(study):
    q = study.target("medium").q
    m = maps.joint_map(study.errors, study.tolerance, q, (2, 3), ((-40 * DEG, 80 * DEG), (-50 * DEG, 60 * DEG)), (6, 6))
    reg = m.region(0.9)
    assert np.array_equal(reg, m.reachable & (np.nan_to_num(m.reliability, nan=-1) >= 0.9))
    b = m.best()
    assert b["reliability"] == np.nanmax(m.reliability)


# ------------------------------------------------------------------ CLI
def test_cli_map_and_best(study, tmp_path, capsys):
    import os

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ex = os.path.join(here, "examples/fanuc_lrmate200id7l_map.toml")
    rc, out, err = _cli(["map", ex, "--size", "6", "5", "--out", str(tmp_path / "m.csv"), "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)
    assert d["status"] == "complete" and d["cells"] == 30 and os.path.exists(tmp_path / "m.csv")
    rc, out, err = _cli(["map", ex, "--grid", "plane", "--size", "4", "4", "--range-mm", "-800", "800", "-800", "800"],
                        capsys)
    assert rc == 0 and "plane map 4 x 4" in out
    rc, out, err = _cli(["best", os.path.join(here, EX), "--target", "medium", "--json", "--out", str(tmp_path / "b.csv")],
                        capsys)
    assert rc == 0
    d = json.loads(out)
    rs = [b["reliability"] for b in d["targets"][0]["branches"]]
    assert rs == sorted(rs, reverse=True)
    rc, out, err = _cli(["map", ex, "--size", "0", "5"], capsys)
    assert rc == 2 and "kinrel: error: --size" in err
    rc, out, err = _cli(["map", ex, "--joints", "2", "9", "--size", "3", "3"], capsys)
    assert rc == 2 and "joint number" in err
    rc, out, err = _cli(["map", ex, "--grid", "plane", "--origin-mm", "0", "0", "3000", "--size", "3", "3"], capsys)
    assert rc == 2 and "no cell" in err
