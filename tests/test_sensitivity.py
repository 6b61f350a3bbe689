"""Sobol' indices of the failure indicator per group of error sources (kinrel.reliability.montecarlo.sensitivity).

Anchor: a linear-Gaussian deviation with a sphere. Tool and base translations of a PUMA
move the tool point exactly linearly, X = e_tool + R^T e_base, each group an isotropic
Gaussian (sigma_t^2 I, sigma_b^2 I), and the tolerance is a sphere of radius r about the
nominal. Then P_f = P(chi2_3 > r^2 / s^2) with s^2 = sigma_t^2 + sigma_b^2, and given
group g's contribution y the other's is N(0, tau^2 I), tau^2 = s^2 - sigma_g^2, so
P(fail | y) = P(ncx2_3(|y|^2 / tau^2) > r^2 / tau^2) and, |y|^2 / sigma_g^2 being chi2_3,
V_g = Var(P(fail | y)) by a 1-D quadrature (scipy) and S_g = V_g / (P_f (1 - P_f)); with
two groups the total index of one is 1 - the first-order index of the other.
"""
import json
import subprocess
import sys
import warnings

import numba
import numpy as np
import pytest
from scipy import integrate, stats

import kinrel.domains as D
from conftest import EXAMPLES
from kinrel import KinrelError, KinrelWarning
from kinrel.geometry.robots import get_robot
from kinrel.reliability import Problem
from kinrel.reliability.montecarlo import parameter_groups, sobol_indices
from kinrel.uncertainty.errormodel import ErrorModel

Q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])
SIG_T = 1e-4


def _linear_problem(ratio, radius_s, *, extra=None, correlations=None, domain=None):
    m = get_robot("puma560")
    sb = ratio * SIG_T
    sig = {**{f"tool_{a}": SIG_T for a in "xyz"}, **{f"base_{a}": sb for a in "xyz"}, **(extra or {})}
    em = ErrorModel.from_spec(m, sigma=sig, correlations=correlations)
    s = float(np.hypot(SIG_T, sb))
    return Problem(em, Q, domain if domain is not None else D.Sphere(radius_s * s)), s


def _exact_first(sg, s, r):
    tau2 = s * s - sg * sg
    pf = stats.chi2.sf(r * r / (s * s), 3)
    e2 = integrate.quad(lambda u: stats.ncx2.sf(r * r / tau2, 3, u * sg * sg / tau2) ** 2 * stats.chi2.pdf(u, 3),
                        0, np.inf, limit=200, epsabs=1e-14)[0]
    return (e2 - pf * pf) / (pf * (1 - pf)), pf


@pytest.mark.parametrize("ratio, radius_s", [(0.8, 2.0), (1.5, 1.5)])
def test_indices_of_a_linear_gaussian_sphere_against_quadrature(ratio, radius_s):
    p, s = _linear_problem(ratio, radius_s)
    r = radius_s * s
    s_tool, pf = _exact_first(SIG_T, s, r)
    s_base, _ = _exact_first(ratio * SIG_T, s, r)
    res = sobol_indices(p, n=150_000, seed=3, confidence=0.999)
    assert res.groups == ("tool", "base")
    assert res.members == (("tool_x", "tool_y", "tool_z"), ("base_x", "base_y", "base_z"))
    assert res.failure_ci[0] <= pf <= res.failure_ci[1]
    exact_first = np.array([s_tool, s_base])
    exact_total = np.array([1 - s_base, 1 - s_tool])
    for est, ci, truth in ((res.first, res.first_ci, exact_first), (res.total, res.total_ci, exact_total)):
        assert np.all(ci[:, 0] <= truth) and np.all(truth <= ci[:, 1]), (est, ci, truth)
    # interactions exist (the sphere is not additive): first-order sum below 1, totals above firsts
    assert res.first_sum_ci[1] < 1.0
    assert np.all(res.total_ci[:, 0] > res.first_ci[:, 1])
    assert res.evaluations == 150_000 * 4 and res.samples == 150_000
    assert res.most_important == ("tool" if ratio < 1 else "base")
    # the first-order variance shares are the groups' shares of s^2 (position), exactly
    share_tool = SIG_T**2 / s**2
    assert np.allclose(res.shares["position"], [share_tool, 1 - share_tool], atol=1e-9)


def test_intervals_match_the_spread_over_seeds():
    # the delta-method standard errors against the standard deviation of 30 independent estimates
    p, _ = _linear_problem(1.0, 1.8)
    runs = [sobol_indices(p, n=4000, seed=s) for s in range(30)]
    z = stats.norm.ppf(0.975)
    for key in ("first", "total"):
        est = np.array([getattr(r, key) for r in runs])
        se = np.mean([(getattr(r, key + "_ci")[:, 1] - getattr(r, key + "_ci")[:, 0]) / (2 * z) for r in runs], axis=0)
        ratio = est.std(axis=0, ddof=1) / se
        assert np.all((ratio > 0.6) & (ratio < 1.5)), (key, ratio)


def test_a_group_without_effect_has_zero_indices_and_one_group_has_all():
    # the tool's rotation about its own z axis does not move the tool point: a position-only
    # sphere never sees it, so f(A_B) = f(A) sample by sample and both indices are exactly 0
    p, _ = _linear_problem(1.0, 2.0, extra={"tool_rz": 1e-3})
    res = sobol_indices(p, groups={"spin": ["tool_rz"]}, n=20_000, seed=1)
    assert res.groups == ("spin", "tool", "base")
    assert res.first[0] == 0.0 and res.total[0] == 0.0
    # every parameter in one group: A_B is B, so both indices are 1 up to the sampling error
    allg = sobol_indices(p, groups={"all": list(p.errors.names)}, n=20_000, seed=1, confidence=0.999)
    assert allg.first_ci[0, 0] <= 1.0 <= allg.first_ci[0, 1]
    assert abs(allg.total[0] - 1.0) < 0.02


def test_per_parameter_indices_respect_the_symmetry():
    p, _ = _linear_problem(1.0, 2.0)
    res = sobol_indices(p, groups="parameters", n=60_000, seed=2, confidence=0.999)
    assert res.groups == p.errors.names
    # six exchangeable parameters (equal sigmas, isotropic sphere): equal indices within their intervals
    for key in ("first", "total"):
        est, ci = getattr(res, key), getattr(res, key + "_ci")
        assert np.max(ci[:, 0]) <= np.min(ci[:, 1]), (key, est)
    assert res.first_sum_ci[0] <= 1.0
    assert np.all(res.total >= res.first)


def test_same_seed_same_numbers_for_any_chunk_and_thread_count():
    p, _ = _linear_problem(0.8, 2.0)
    a = sobol_indices(p, n=10_000, seed=7)
    b = sobol_indices(p, n=10_000, seed=7, chunk=777)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        c = sobol_indices(p, n=10_000, seed=7, chunk=4096)
    finally:
        numba.set_num_threads(before)
    for r in (b, c):
        assert np.array_equal(a.first, r.first) and np.array_equal(a.total, r.total)
        assert np.array_equal(a.first_ci, r.first_ci) and a.failures == r.failures
    d = sobol_indices(p, n=10_000, seed=8)
    assert not np.array_equal(a.first, d.first)
    e = sobol_indices(p, n=10_000, seed=None)
    f = sobol_indices(p, n=10_000, seed=e.seed_entropy)
    assert np.array_equal(e.total, f.total)


def test_within_group_correlation_kept_cross_group_refused():
    corr_in = [("tool_x", "tool_y", 0.6)]
    p, _ = _linear_problem(1.0, 2.0, correlations=corr_in)
    res = sobol_indices(p, n=5000, seed=0)
    assert res.groups == ("tool", "base")
    p2, _ = _linear_problem(1.0, 2.0, correlations=[("tool_x", "base_y", 0.3)])
    with pytest.raises(KinrelError, match=r"base_y \(base\) and tool_x \(tool\) are correlated"):
        sobol_indices(p2, n=5000)
    # merging the two into one user group makes it valid
    names, cols = parameter_groups(p2.errors, {"xy": ["tool_x", "base_y"]})
    assert names == ("xy", "tool", "base") and cols[0] == (1, 3)  # base_* come first in the model's order


@pytest.mark.parametrize("kw, match", [
    (dict(n=1), "n: expected an integer >= 2"),
    (dict(n=2.5), "n: expected an integer"),
    (dict(chunk=0), "chunk"),
    (dict(confidence=1.0), "confidence"),
    (dict(groups="bogus"), "groups"),
    (dict(groups={"g": ["nope"]}), "not a random parameter"),
    (dict(groups={"g": ["tool_x"], "h": ["tool_x"]}), "both"),
    (dict(groups={"g": []}), "at least one"),
    (dict(groups={"tool": ["tool_x"]}), "name of a source group"),
])
def test_bad_input_raises(kw, match):
    p, _ = _linear_problem(1.0, 2.0)
    with pytest.raises(KinrelError, match=match):
        sobol_indices(p, **kw)


def test_no_failure_warns_and_gives_undefined_indices():
    p, _ = _linear_problem(1.0, 50.0)
    with pytest.warns(KinrelWarning, match="no sample"):
        res = sobol_indices(p, n=2000)
    assert np.all(np.isnan(res.first)) and res.most_important is None
    json.dumps(res.to_dict(), allow_nan=False)  # NaN -> null
    p, _ = _linear_problem(1.0, 3.3)  # P_f ~ 1.5e-2 of 2 * 2000: few failures
    with pytest.warns(KinrelWarning, match="normal-approximation intervals"):
        sobol_indices(p, n=2000)


def test_cli_sensitivity_on_the_insertion_study():
    study = str(EXAMPLES / "fanuc_lrmate200id7l_insertion.toml")
    cmd = [sys.executable, "-m", "kinrel.cli", "sensitivity", study, "--samples", "4000", "--target", "extended", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rec = json.loads(out.stdout)
    (r,) = rec["results"]
    assert r["target"] == "extended" and r["samples"] == 4000
    assert [row["group"] for row in r["indices"]] == ["manufacturing", "misalignment", "encoder", "tool"]
    assert abs(sum(row["position_share"] for row in r["indices"]) - 1) < 1e-9
    txt = subprocess.run(cmd[:-1], capture_output=True, text=True, timeout=300)
    assert txt.returncode == 0 and "most important" in txt.stdout
    bad = subprocess.run(cmd[:-1] + ["--group", "oops"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith("kinrel: error: --group")
    assert "Traceback" not in bad.stderr


def test_figure_from_results_and_records():
    from kinrel.report.sensitivity import sensitivity_indices

    p, _ = _linear_problem(0.8, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = sobol_indices(p, n=3000)
    for arg in (res, [res, res], res.to_dict()):
        fig = sensitivity_indices(arg)
        gids = {a.get_gid() for ax in fig.axes for a in ax.patches}
        assert {"sensitivity:first", "sensitivity:total", "sensitivity:position_share"} <= gids
    assert len(sensitivity_indices([res, res]).axes) == 2
    with pytest.raises(KinrelError):
        sensitivity_indices([])
