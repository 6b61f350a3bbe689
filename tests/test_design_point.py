"""FORM/SORM: the mirrored design-point search and the SORM formula chosen at each design point.

Anchors (independent of kinrel): errors on the tool translations only, so the position
deviation is exactly X = e (the tool offsets, tool frame) and the whitened limit state is
known in closed form.

* An octagonal prism (two boxes, one turned 45 deg about z): ten design points, the foot
  of the perpendicular on each of its ten faces, at beta = half-width / sigma.
* A sphere of radius r (sigmas) whose centre is off the mean by c (a systematic tool
  offset): the failure region |z + c e_x| > r, exact P_f = P(ncx2_3(c^2) > r^2) (scipy);
  the nearest design point beta = r - c with both curvatures -1/r, so Breitung is
  Phi(-beta) / (1 - beta / r) and Tvedt needs 1 + (beta + 1) kappa > 0, i.e. c > 1.
"""
import math
import warnings

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

import kinrel.domains as D
from kinrel import KinrelWarning
from kinrel.geometry.robots import get_robot
from kinrel.reliability import Problem, estimate
from kinrel.uncertainty.errormodel import ErrorModel

S = 1e-4
Q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.1])


def _tool(domain, mean_x=0.0):
    m = get_robot("puma560")
    em = ErrorModel.from_spec(m, sigma={"tool_x": S, "tool_y": S, "tool_z": S},
                              mean={"tool_x": mean_x * S} if mean_x else None)
    return Problem(em, Q, domain)


def _quiet(p, method, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = estimate(p, method, **kw)
    return r, [str(x.message) for x in w]


def _prism():
    R = Rotation.from_euler("z", 45, degrees=True).as_matrix()
    inner = D.Box(lower=[-3.0 * S, -3.2 * S, -4.0 * S], upper=[3.0 * S, 3.2 * S, 4.0 * S])
    turned = D.Box(lower=[-3.4 * S, -3.6 * S, -4.5 * S], upper=[3.4 * S, 3.6 * S, 4.5 * S], rotation=R)
    r2 = 1 / math.sqrt(2)
    feet = [(3.0, (1, 0, 0)), (3.2, (0, 1, 0)), (3.4, (r2, r2, 0)), (3.6, (-r2, r2, 0)), (4.0, (0, 0, 1))]
    pts = [b * np.array(n) for b, n in feet]
    return _tool(D.Intersection(inner, turned)), np.array(pts + [-x for x in pts])


@pytest.mark.parametrize("seed, starts", [(1, 8), (4, 8), (0, 0)])
def test_form_finds_every_mirror_design_point_of_a_symmetric_prism(seed, starts):
    # before the mirrored starts, seeds 1 and 4 found 7 of the 10 points (and starts=0 six)
    p, exact = _prism()
    f, _ = _quiet(p, "form", seed=seed, starts=starts)
    Z = np.array([d["z"] for d in f.details["design_points"]])
    assert len(Z) == 10
    for x in exact:  # every face's foot point, at its exact place
        assert np.min(np.linalg.norm(Z - x, axis=1)) < 1e-6, x
    betas = np.linalg.norm(exact, axis=1)
    assert abs(f.details["pf_series_sum"] / stats.norm.sf(betas).sum() - 1) < 1e-6
    assert f.details["starts"]["mirrored"] > 0
    assert f.details["starts"]["random"] == starts


def test_sorm_uses_breitung_where_tvedt_is_undefined():
    # c = 0.5 < 1: at the near point (beta = 3.5, kappa = -1/4) Tvedt's 1 + (beta + 1) kappa < 0
    r, c = 4.0, 0.5
    p = _tool(D.Sphere(r * S), mean_x=c)
    s, warns = _quiet(p, "sorm", seed=1)
    near = s.details["design_points"][0]
    assert abs(near["beta"] - (r - c)) < 1e-6
    assert np.allclose(near["curvatures"], -1 / r, rtol=1e-3)
    assert near["sorm_formula"] == "breitung" and math.isnan(near["pf_tvedt"])
    breitung = stats.norm.sf(r - c) / (1 - (r - c) / r)  # by hand: (1 + beta kappa)^-1/2 twice
    assert abs(near["pf_breitung"] / breitung - 1) < 2e-3
    assert abs(near["pf_sorm"] / breitung - 1) < 2e-3
    assert any("Breitung's formula is used" in n for n in s.notes)
    # the far side (beta = r + c) is a stationary point where no correction is defined: FORM, with a warning
    far = [d for d in s.details["design_points"] if d["sorm_formula"] == "form"]
    assert len(far) == 1 and abs(far[0]["beta"] - (r + c)) < 1e-6
    assert any("no curvature correction is defined at design point(s) 2" in w for w in warns)
    exact = stats.ncx2.sf(r * r, 3, c * c)
    f, _ = _quiet(p, "form", seed=1)
    assert abs(s.failure_probability - exact) < abs(f.failure_probability - exact)
    assert abs(s.failure_probability - sum(d["pf_sorm"] for d in s.details["design_points"])) < 1e-15
    assert "Breitung" in s.details["approximation"]


def _tvedt_by_hand(beta, kappas):
    phi, Phi = stats.norm.pdf(beta), stats.norm.cdf(-beta)
    a1 = Phi * np.prod([1 / math.sqrt(1 + beta * k) for k in kappas])
    a2 = (beta * Phi - phi) * (np.prod([(1 + beta * k) ** -0.5 for k in kappas])
                               - np.prod([(1 + (beta + 1) * k) ** -0.5 for k in kappas]))
    a3 = (beta + 1) * (beta * Phi - phi) * (np.prod([(1 + beta * k) ** -0.5 for k in kappas])
                                            - np.prod([complex(1 + beta * k, k) ** -0.5 for k in kappas]).real)
    return a1 + a2 + a3


def test_sorm_uses_tvedt_where_it_is_defined():
    r, c = 5.5, 2.0  # c > 1: Tvedt defined at the near point (beta = 3.5)
    p = _tool(D.Sphere(r * S), mean_x=c)
    s, _ = _quiet(p, "sorm", seed=1)
    near = s.details["design_points"][0]
    assert near["sorm_formula"] == "tvedt"
    beta, kap = r - c, [-1 / r, -1 / r]
    assert abs(near["pf_tvedt"] / _tvedt_by_hand(beta, kap) - 1) < 3e-3
    assert abs(near["pf_breitung"] / (stats.norm.sf(beta) / (1 - beta / r)) - 1) < 2e-3
    psi = stats.norm.pdf(beta) / stats.norm.sf(beta)
    assert abs(near["pf_hohenbichler"] / (stats.norm.sf(beta) / (1 - psi / r)) - 1) < 2e-3
    exact = stats.ncx2.sf(r * r, 3, c * c)
    f, _ = _quiet(p, "form", seed=1)
    assert abs(s.failure_probability - exact) < abs(f.failure_probability - exact)


def test_sorm_warns_instead_of_a_confident_number_when_no_correction_is_defined():
    # a sphere centred on the mean: every design point has 1 + beta kappa = 0 (the surface wraps the nominal)
    p = _tool(D.Sphere(4.0 * S))
    with pytest.warns(KinrelWarning, match="no curvature correction is defined"):
        s = estimate(p, "sorm", seed=1)
    dps = s.details["design_points"]
    assert dps and all(d["sorm_formula"] == "form" for d in dps)
    assert abs(s.failure_probability - sum(d["pf_form"] for d in dps)) < 1e-15
    assert s.details["pf_breitung_sum"] is None and s.details["pf_tvedt_sum"] is None
    assert any("no curvature correction is defined" in w for w in s.warnings)
