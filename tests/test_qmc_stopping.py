"""qmc's stopping rule keeps its 95 % coverage when the target interval is wide (issue 16).

Stopping on the spread of the very replicates that decided the stop under-covered: with
``ci_half_width = 2e-3`` on the insertion study's compact target, 368 of 400 seeds (92.0 %)
covered R. Now, the first time the target is met, as many fresh scramblings join the
estimate before it may stop. Reference: plain Monte Carlo with 1.3e8 samples (half-width
4e-5, 50 times narrower than the interval tested), not an estimate of the method under test.
"""
import math

import numpy as np
import pytest

from conftest import EXAMPLES
from kinrel.reliability import Problem, estimate


@pytest.fixture(scope="module")
def problem():
    from kinrel.study import load_study

    s = load_study(EXAMPLES / "fanuc_lrmate200id7l_insertion.toml")
    t = s.target("compact")
    return Problem(s.errors, t.q, s.tolerance, t.name)


def test_stopping_adds_fresh_scramblings(problem):
    r = estimate(problem, "qmc", ci_half_width=2e-3, seed=0)
    assert r.details["replicates"] == 32 and r.half_width <= 2e-3
    fixed = estimate(problem, "qmc", samples=16 * 1024, seed=0)
    assert fixed.details["replicates"] == 16  # a fixed budget is unchanged


@pytest.mark.slow
def test_coverage_at_a_wide_target(problem):
    ref = estimate(problem, "mc", ci_half_width=4e-5, seed=12345, max_samples=10**9)
    assert ref.half_width <= 4e-5
    n = 300
    cis = [estimate(problem, "qmc", ci_half_width=2e-3, seed=s).ci for s in range(n)]
    hits = sum(lo <= ref.reliability <= hi for lo, hi in cis)
    sd = math.sqrt(0.95 * 0.05 / n)
    # binomial: at a true 95 % the count falls below 95 % - 2.58 sd in 0.5 % of runs of this test
    assert hits / n >= 0.95 - 2.58 * sd, f"coverage {hits}/{n}"
    assert np.isfinite(ref.reliability)
