"""Beyond first order: |R_method - R_exact| of first order, second order and unscented on a FANUC 7L grid.

Grid: configurations of the LR Mate 200iD/7L (the insertion study's three targets, the elbow
2 and 5 deg from stretched, the wrist 2 and 5 deg from singular) x sigma scalings (x1, x5,
x20) of the insertion study's errors, with the tolerance (cylinder r = 1 mm, h = 2 mm; +-3 deg
W,P,R) scaled by the same factor so R stays away from 0 and 1 (the nonlinear terms grow as
sigma^2 against a tolerance ~ sigma); then poses where first order fails (``SLAB_CONFIGS``):
joint errors on J2, J3 at the stretched elbow and a tolerance tight along the direction
whose first-order variance vanishes there. The truth is exact Monte Carlo (``cv``: the control
variate on the first-order pose, to a 95 % half-width of ``--hw``, default 2e-4).

Printed: the table, the cost per pose of each method (the best of five estimates on a fresh problem, its
propagation included, and the ratio to first order, all timed in this run), the goal check (where first order is off by
more than 1e-3, does second order or unscented cut the error at least 5x?) and the validity
indicator's false "trusted" rate (first order off by more than EPS = 1e-3 although marked
trusted). ``--quick`` runs a smaller grid with a looser truth.

Run: ``PYTHONPATH=src python benchmarks/bench_beyond_first_order.py [--quick] [--hw 2e-4]``.
"""
from __future__ import annotations

import argparse
import time
import warnings
from typing import Any

import numpy as np

import kinrel
import kinrel.domains as D
from kinrel import KinrelWarning
from kinrel.reliability import estimate
from kinrel.reliability.problem import Problem
from kinrel.uncertainty import ErrorModel, propagate

EPS = 1e-3
STUDY = "examples/fanuc_lrmate200id7l_insertion.toml"
#: name -> joints (deg, controller convention); J3_mech = J2 + J3 is 85.2 deg when stretched.
CONFIGS = {
    "compact": [0, -20, -30, 0, -60, 0],
    "medium": [0, 25, 0, 0, -90, 0],
    "extended": [0, 50, 20, 0, -110, 0],
    "elbow-5deg": [0, 50, 30.2, 0, -120.2, 0],
    "elbow-2deg": [0, 50, 33.2, 0, -123.2, 0],
    "wrist-5deg": [0, 25, 0, 0, -5, 0],
    "wrist-2deg": [0, 25, 0, 0, -2, 0],
}
SCALES = (1.0, 5.0, 20.0)


#: Poses where first order is known to fail: only theta_2, theta_3 errors (sigma = 0.05 deg x scale), no tool, the
#: elbow stretched (0 deg) or 2 deg from it, and a slab tight along the in-plane direction whose first-order variance
#: vanishes at the singularity (half-width h_mm at x20, scaled by (scale / 20)^2 like the quadratic shortening).
SLAB_CONFIGS = {"slab-elbow-0deg": [0, 50, 35.2, 0, -90, 0], "slab-elbow-2deg": [0, 50, 33.2, 0, -90, 0]}
SLAB_SCALES = (5.0, 20.0)
SLAB_H_MM = (0.3, 0.6, 1.2)


def slab_problem(st: Any, qd: list[float], scale: float, h_mm: float) -> Problem:
    model = st.errors.model.with_tool(np.eye(4))
    sig = np.deg2rad(0.05 * scale)
    em = ErrorModel.from_spec(model, sigma={"theta_2": sig, "theta_3": sig})
    q = np.deg2rad(qd)
    C = propagate(em, q, limits="ignore").cov[:3, :3]
    V = np.linalg.eigh(C)[1][:, [1, 0, 2]]  # the in-plane direction of least variance first (0: out of plane)
    V[:, 2] *= np.linalg.det(V)
    h = h_mm * 1e-3 * (scale / 20.0) ** 2
    return Problem(em, q, D.Box(half_widths=[h, 1.0, 1.0], rotation=V), f"{qd[2]:g}/{scale:g}/h{h_mm:g}")


def domain(scale: float) -> D.Domain:
    return D.Product(D.Cylinder(radius=1e-3 * scale, height=2e-3 * scale, axis="tool_z"),
                     D.AngleBox(delta=np.deg2rad([3, 3, 3]) * scale, convention="wpr", mode="deviation"))


def timed(problem: Problem, method: str, repeat: int = 5) -> tuple[float, float, Any]:
    """(R, best wall time of a fresh problem (its propagation included), result)."""
    best, r = np.inf, None
    for _ in range(repeat):
        fresh = Problem(problem.errors, problem.q, problem.domain, problem.name)
        t0 = time.perf_counter()
        r = estimate(fresh, method)
        best = min(best, time.perf_counter() - t0)
    assert r is not None
    return r.reliability, best, r


def cv_correlations(problems: list[Problem], n: int = 200_000) -> None:
    """auto's question: does the quadratic model's indicator correlate more with the exact one than the linear one?

    On the MC's own exact samples (parameters and deviations), the indicators of the exact
    deviation, of the first-order deviation ``J e`` and of the quadratic model
    ``J e + 1/2 e^T H e``: their correlations with the exact one and the control variate's
    variance reduction ``1 / (1 - rho^2)``; and the cost of evaluating the quadratic model per
    sample against the fused exact kernel (both timed here).
    """
    from kinrel.reliability.montecarlo import sample_deviations
    from kinrel.uncertainty import propagate_second_order

    print()
    print("| pose | corr(exact, first order) | VRF | corr(exact, quadratic) | VRF | quadratic / exact sample cost |")
    print("|---|---|---|---|---|---|")
    for p in problems:
        t0 = time.perf_counter()
        x, inside, E = sample_deviations(p, n, seed=3, return_parameters=True)
        t_exact = time.perf_counter() - t0
        so = propagate_second_order(p.errors, p.q, limits="ignore")
        t0 = time.perf_counter()
        yq = E @ so.jacobian.T + 0.5 * np.einsum("ni,kij,nj->nk", E, so.hessian, E, optimize=True)
        cq = p.domain.contains(yq)
        t_quad = time.perf_counter() - t0
        c1 = p.domain.contains(E @ so.jacobian.T)
        y = inside.astype(float)
        r1 = float(np.corrcoef(y, c1.astype(float))[0, 1]) if 0 < y.mean() < 1 else float("nan")
        r2 = float(np.corrcoef(y, cq.astype(float))[0, 1]) if 0 < y.mean() < 1 else float("nan")
        vrf = [1 / (1 - r**2) if r**2 < 1 else np.inf for r in (r1, r2)]
        print(f"| {p.name} | {r1:.4f} | {vrf[0]:.0f} | {r2:.4f} | {vrf[1]:.0f} | "
              f"{t_quad / t_exact:.1f} |")


def _rename(p: Problem, name: str) -> Problem:
    return Problem(p.errors, p.q, p.domain, name)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--hw", type=float, default=2e-4)
    args = ap.parse_args()
    st = kinrel.load_study(STUDY)
    configs = dict(list(CONFIGS.items())[::2]) if args.quick else CONFIGS
    hw = max(args.hw, 1e-3) if args.quick else args.hw
    rows = []
    cost: dict[str, list[float]] = {"analytic": [], "second_order": [], "unscented": []}
    warnings.simplefilter("ignore", KinrelWarning)
    cases = [(st, qd, s, None, f"{name} x{s:g}") for name, qd in configs.items() for s in SCALES]
    slabs = [(st, qd, s, h, f"{name} x{s:g} h{h:g}mm") for name, qd in SLAB_CONFIGS.items() for s in SLAB_SCALES
             for h in SLAB_H_MM]
    for _, qd, s, h, label in cases + (slabs[::3] if args.quick else slabs):
        if h is None:
            p = Problem(st.errors.scaled(s), np.deg2rad(qd), domain(s), label)
        else:
            p = _rename(slab_problem(st, qd, s, h), label)
        t0 = time.perf_counter()
        ex = estimate(p, "cv", ci_half_width=hw, max_samples=400_000_000)
        t_mc = time.perf_counter() - t0
        r1, c1, _ = timed(p, "analytic")
        r2, c2, res2 = timed(p, "second_order")
        ut, cu, _ = timed(p, "unscented")
        cost["analytic"].append(c1)
        cost["second_order"].append(c2)
        cost["unscented"].append(cu)
        v = res2.details["validity"]
        rows.append(dict(name=p.name, exact=ex.reliability, hw=ex.half_width, n=ex.samples, t_mc=t_mc,
                         e1=r1 - ex.reliability, e2=r2 - ex.reliability,
                         eu=ut - ex.reliability, trusted=v["trusted"], shift=v["r_shift"],
                         skew=max(abs(x) for x in res2.details["skewness"])))
        r = rows[-1]
        print(f"{r['name']:<28} R_exact {r['exact']:.5f} +-{r['hw']:.1e}  first {r['e1']:+.2e}  "
              f"second {r['e2']:+.2e}  unscented {r['eu']:+.2e}  "
              f"trusted {r['trusted']!s:<5} shift {r['shift']:+.1e} max|skew| {r['skew']:.2f}  "
              f"(MC {r['n']:.2e} samples, {r['t_mc']:.1f} s)", flush=True)
    print()
    print("| pose | R exact (±95 %) | first order | second order | unscented | trusted | R shift | max abs skew |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['exact']:.4f} ± {r['hw']:.1e} | {r['e1']:+.1e} | {r['e2']:+.1e} | "
              f"{r['eu']:+.1e} | {'yes' if r['trusted'] else 'no'} | {r['shift']:+.1e} | {r['skew']:.2f} |")
    print()
    c1 = np.median(cost["analytic"])
    for k, v in cost.items():
        print(f"cost per pose {k:<20} median {np.median(v) * 1e3:7.2f} ms   ratio to first order {np.median(v) / c1:5.1f}")
    bad = [r for r in rows if abs(r["e1"]) > EPS]
    print()
    print(f"poses where first order is off by > {EPS:g}: {len(bad)} of {len(rows)}")
    for key, label in (("e2", "second order"), ("eu", "unscented")):
        met = sum(abs(r[key]) * 5 <= abs(r["e1"]) + 1e-12 for r in bad)
        print(f"  {label:<24} cuts the error >= 5x at {met} of {len(bad)}")
    best = sum(min(abs(r["e2"]), abs(r["eu"])) * 5 <= abs(r["e1"]) for r in bad)
    print(f"  best of the two          cuts the error >= 5x at {best} of {len(bad)}")
    cv_correlations([Problem(st.errors, np.deg2rad(CONFIGS["extended"]), domain(1.0), "extended x1"),
                     Problem(st.errors.scaled(20.0), np.deg2rad(CONFIGS["extended"]), domain(20.0), "extended x20"),
                     Problem(st.errors.scaled(20.0), np.deg2rad(CONFIGS["wrist-2deg"]), domain(20.0), "wrist-2deg x20"),
                     _rename(slab_problem(st, SLAB_CONFIGS["slab-elbow-0deg"], 20.0, 0.3), "slab-elbow-0deg x20 h0.3mm"),
                     _rename(slab_problem(st, SLAB_CONFIGS["slab-elbow-2deg"], 20.0, 1.2), "slab-elbow-2deg x20 h1.2mm")])
    trusted = [r for r in rows if r["trusted"]]
    false = [r for r in trusted if abs(r["e1"]) > EPS]
    print(f"validity: {len(trusted)} poses trusted, {len(false)} falsely (|first - exact| > {EPS:g}); "
          f"{sum(not r['trusted'] and abs(r['e1']) <= EPS for r in rows)} flagged although first order was within {EPS:g}")


if __name__ == "__main__":
    main()
