"""The contract every estimator of ESTIMATORS keeps (the pattern of scipy's QMCEngineTests).

One parametrised class over every method name: the result's fields and shapes, the same
seed giving the same result (and a recorded entropy repeating a seed-less run), option
names checked with the valid ones listed, a typed keyword-only signature with its
parameters documented, and the chi-square anchors of an exactly linear-Gaussian
deviation (REFERENCE.md): tool translations with sigma SIG in every axis and a sphere of
radius r sigma give R = chi2(3).cdf(r^2); a half-space dp_x <= 3 sigma gives R = Phi(3),
where FORM/SORM are exact too.
"""
import inspect
import json
import warnings

import numpy as np
import pytest
from scipy import stats

import kinrel.domains as D
from kinrel import KinrelError, KinrelWarning
from kinrel.reliability import ESTIMATORS, SAMPLING_METHODS, ReliabilityResult, estimate, get_estimator
from test_montecarlo import SIG, _tool_problem

#: Quick settings per method (exact sample counts where the method takes them).
QUICK = {
    "analytic": {},
    "second_order": {},
    "unscented": {},
    "mc": dict(samples=1 << 16),
    "qmc": dict(samples=1 << 14),
    "lhs": dict(samples=1 << 15),
    "cv": dict(samples=1 << 14),
    "is": dict(samples=2048),
    "subset": dict(samples=4000),
    "form": dict(starts=4),
    "sorm": dict(starts=4),
    "auto": dict(ci_half_width=2e-3),
}
INTERVAL = ("mc", "qmc", "lhs", "cv", "is", "subset", "auto")
APPROXIMATIONS = ("form", "sorm")
#: Deterministic moment approximations (no samples, no seed; the sampling options are ignored, as for analytic).
MOMENTS = ("second_order", "unscented")
SEEDED = tuple(m for m in ESTIMATORS if m != "analytic" and m not in MOMENTS)


def _run(method, problem, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", KinrelWarning)
        return estimate(problem, method, **{**QUICK[method], **kw})


@pytest.fixture(scope="module")
def sphere():
    return _tool_problem(2.0)


@pytest.fixture(scope="module")
def half_space():
    return _tool_problem(3.0, domain=D.Box(lower=[-np.inf] * 3, upper=[3 * SIG, np.inf, np.inf]))


def test_every_method_is_covered():
    assert set(QUICK) == set(ESTIMATORS)
    assert set(SAMPLING_METHODS) <= set(INTERVAL)


@pytest.mark.parametrize("method", list(ESTIMATORS))
class TestEstimatorContract:
    def test_result_fields_and_shapes(self, method, sphere):
        r = _run(method, sphere, seed=3)
        assert isinstance(r, ReliabilityResult) and r.method == method and r.target == sphere.name
        assert 0.0 <= r.reliability <= 1.0
        assert r.failure_probability == pytest.approx(1.0 - r.reliability, abs=1e-15)
        assert r.elapsed_s >= 0.0
        assert r.exact is (method not in APPROXIMATIONS + MOMENTS)
        if method == "analytic":
            assert r.samples is None and r.model == "first-order Gaussian"
        elif method in MOMENTS:
            assert r.samples is None and r.model in ("second-order (quadratic) model", "unscented transform")
        else:
            assert isinstance(r.samples, int) and r.samples > 0
            assert r.model.startswith("exact kinematics")
        for h in r.history:
            assert len(h) == 4 and h[2] <= h[1] <= h[3]
        if r.history:
            assert [h[0] for h in r.history] == sorted(h[0] for h in r.history)
        json.dumps(r.to_dict())  # JSON-ready

    def test_interval_carried_where_the_method_gives_one(self, method, sphere):
        r = _run(method, sphere, seed=3, confidence=0.99) if method in INTERVAL else _run(method, sphere, seed=3)
        if method in INTERVAL:
            lo, hi = r.ci
            assert 0.0 <= lo <= r.reliability <= hi <= 1.0
            assert r.confidence == 0.99 and r.half_width == pytest.approx(0.5 * (hi - lo))
            assert r.to_dict()["ci"] == [lo, hi]
        else:
            assert r.ci is None and r.half_width is None

    def test_same_seed_same_result(self, method, sphere):
        a, b = _run(method, sphere, seed=7), _run(method, sphere, seed=7)
        assert (a.reliability, a.ci, a.samples, a.failure_probability) == (b.reliability, b.ci, b.samples,
                                                                          b.failure_probability)
        if method in SEEDED:
            # no seed: fresh entropy, recorded, and passing it back repeats the run
            c = _run(method, sphere)
            entropy = c.details["seed_entropy"]
            assert isinstance(entropy, int)
            d = _run(method, sphere, seed=entropy)
            assert (c.reliability, c.ci, c.samples) == (d.reliability, d.ci, d.samples)

    def test_unknown_option_names_the_valid_ones(self, method, sphere):
        params = [p for p in inspect.signature(get_estimator(method)).parameters if p != "problem"]
        with pytest.raises(KinrelError, match=r"unknown option\(s\) 'bogus'; valid options: ") as e:
            estimate(sphere, method, bogus=1)
        listed = str(e.value).split("valid options: ")[1].split(", ")
        assert set(params) <= set(listed)

    def test_bad_option_value_raises(self, method, sphere):
        bad = {"analytic": dict(rtol=-1.0), "second_order": dict(rtol=-1.0), "unscented": dict(alpha=-1.0),
               "form": dict(starts=-1), "sorm": dict(max_iter=0)}.get(method,
                                                                                               dict(confidence=1.5))
        with pytest.raises(KinrelError):
            estimate(sphere, method, **bad)

    def test_typed_keyword_only_signature_documented(self, method):
        f = get_estimator(method)
        sig = inspect.signature(f)
        params = list(sig.parameters.values())
        assert params[0].name == "problem"
        doc = inspect.getdoc(f) or ""
        assert "Parameters" in doc and "Returns" in doc
        for p in params[1:]:
            assert p.kind is inspect.Parameter.KEYWORD_ONLY, p.name
            assert p.annotation is not inspect.Parameter.empty, p.name
            assert p.name in doc, p.name
        if method in SEEDED:
            assert sig.parameters["seed"].default == 0  # one seed convention: reproducible by default

    def test_chi2_anchor(self, method, sphere, half_space):
        if method in APPROXIMATIONS:
            # FORM/SORM: exact only where the limit state is a hyperplane
            r = _run(method, half_space, seed=1)
            assert r.failure_probability == pytest.approx(stats.norm.sf(3.0), rel=1e-3)
            return
        truth = stats.chi2(3).cdf(2.0**2)
        r = _run(method, sphere, seed=11, confidence=0.999)
        if method in ("analytic",) + MOMENTS:  # a linear deviation: the moment methods are exact too
            assert abs(r.reliability - truth) <= r.details["error_estimate"] + 1e-12
        else:
            assert r.ci[0] <= truth <= r.ci[1]
        r = _run(method, half_space, seed=11, confidence=0.999)
        if method in ("analytic",) + MOMENTS:
            assert abs(r.reliability - stats.norm.cdf(3.0)) <= r.details["error_estimate"] + 1e-12
        else:
            assert r.ci[0] <= stats.norm.cdf(3.0) <= r.ci[1]

    def test_baselines_only_when_asked(self, method, sphere):
        if method in ("analytic",) + MOMENTS:  # accepted with the sampling options, and said to be ignored
            assert any("baselines" in n for n in _run(method, sphere, baselines=True).notes)
            return
        if method in APPROXIMATIONS:
            with pytest.raises(KinrelError, match="baselines"):
                _run(method, sphere, baselines=True)
            return
        assert "baselines" not in _run(method, sphere, seed=2).details
        d = _run(method, sphere, seed=2, baselines=True).details
        assert {"worst_case", "joint_clearance"} <= set(d["baselines"])
        assert d["baselines_elapsed_s"] >= 0.0 and d["baselines_samples"] == 0  # no theta_i errors here
