"""Monte Carlo throughput and time-to-interval: kinrel's fused kernel vs plain NumPy.

Run: .venv/bin/python benchmarks/bench_montecarlo.py

Everything is measured in this one run on this machine and printed as ratios:

1. throughput of exact-kinematics sampling + membership on the FANUC LR Mate 200iD/7L
   insertion tolerance (cylinder r = 1 mm, h = 2 mm along tool z, +-3 deg W,P,R of the
   deviation rotation; 24 DH errors, sigma of angles 0.03-0.07 deg, lengths
   0.01-0.05 mm, rho(theta2, theta3) = 0.42, rho(alpha4, alpha5) = 0.38,
   rho(a2, d4) = -0.21): kinrel ``mc`` kernel vs a chunked vectorised NumPy
   implementation of the same computation (numpy Generator, Cholesky, batched 4x4 DH
   products, the domain's vectorised ``contains``), with the kernel's single-thread and
   control-variate costs and the position / orientation parts counted in the same samples,
   both timed back to back in ROUNDS interleaved rounds (the best of each, and the range of
   the per-round ratios: on a shared virtual machine the load changes within seconds);
2. time to a 95 % half-width of 5e-4 on the compact/medium/extended configurations:
   kinrel ``auto`` (wall time of the call, compilation excluded) vs plain NumPy MC, whose
   N is fixed by the binomial variance (N = z^2 R (1-R) / hw^2) times its measured cost per
   sample;
3. the planar 2R ppm example (failure ~1.5e-6 within +-10 %) with ``is``;
4. Table 9 (circle r = 0.7 mm): Monte Carlo vs the analytic 0.9372.

Part 1 ends with where the fused kernel's time goes: each stage of its lane loop
(normals, correlation and laws, exact chain, membership, first-order control) timed alone
on one thread (CPU time, so that other work on the machine counts less).
"""
import time
import warnings

import numba
import numpy as np

import kinrel.domains as D
from bench_fk import cpu_best
from kinrel._numba.rng import ZIG_R, normals_lanes, seed_key
from kinrel.domains.encoding import contains_lanes
from kinrel.geometry.robots import get_robot
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.reliability import Problem, estimate
from kinrel.reliability import montecarlo as K
from kinrel.reliability.montecarlo import kernels as KL
from kinrel.uncertainty.errormodel import ErrorModel

warnings.simplefilter("ignore")

ROUNDS = 5  # interleaved rounds of the throughput comparison (part 1)


def fanuc_problem(cfg):
    m = get_robot("fanuc_lrmate200id7l")
    rng = np.random.default_rng(7)
    sig = {}
    for i in range(1, 7):
        for p in ("theta", "alpha"):
            sig[f"{p}_{i}"] = np.radians(rng.uniform(0.03, 0.07))
        for p in ("a", "d"):
            sig[f"{p}_{i}"] = rng.uniform(0.01, 0.05) * 1e-3
    em = ErrorModel.from_spec(
        m, sigma=sig, correlations=[("theta_2", "theta_3", 0.42), ("alpha_4", "alpha_5", 0.38), ("a_2", "d_4", -0.21)]
    )
    dom = D.Product(D.Cylinder(1e-3, 2e-3, "tool_z"), D.AngleBox(np.radians([3.0, 3.0, 3.0])))
    return Problem(em, m.configuration(cfg), dom, cfg)


def numpy_mc(problem, N, seed=0, chunk=50_000):
    """Plain vectorised NumPy MC of the same computation (the baseline)."""
    em, m = problem.errors, problem.model
    rng = np.random.default_rng(seed)
    L = em.cholesky()
    sd = em.std
    idx = {n: i for i, n in enumerate(em.names)}
    qm = m.to_mechanical(problem.q)
    Tn = problem.nominal_pose
    Rn, pn = Tn[:3, :3], Tn[:3, 3]
    inside = 0
    done = 0
    while done < N:
        n = min(chunk, N - done)
        E = (rng.standard_normal((n, em.size)) @ L.T) * sd + em.means

        def par(name, nominal):
            return nominal + (E[:, idx[name]] if name in idx else 0.0)

        T = np.broadcast_to(m.base, (n, 4, 4)).copy()
        for i in range(m.n):
            j = str(i + 1)
            th = par("theta_" + j, m.offset[i]) + qm[i]
            al = par("alpha_" + j, m.alpha[i])
            a = par("a_" + j, m.a[i])
            d = par("d_" + j, m.d[i])
            ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
            A = np.zeros((n, 4, 4))
            A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
            A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
            A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
            A[:, 3, 3] = 1.0
            T = T @ A
        T = T @ m.tool
        dp = (T[:, :3, 3] - pn) @ Rn
        dw = matrix_to_rotvec(Rn.T @ T[:, :3, :3])
        inside += int(np.count_nonzero(problem.domain.contains(np.concatenate([dp, dw], axis=1))))
        done += n
    return inside / N


@numba.njit(cache=True)
def _stages(stage, n, key, kinds, vals, c0, s0, pmap, cidx, consts, means, codes, lpar, ldiag, orow, ocol, oval,
            nonnormal, dcodes, dparams, J, qM, qo, qptr, rG, rlo, rhi):
    """The lane loop of the fused kernel with only the stages in the bit mask ``stage``
    (1 normals, 2 L z and laws, 4 exact chain, 8 membership, 16 first-order membership);
    the others work on the arrays of the first group."""
    L = KL.LANES
    S, Z, E, P, W, F = KL.lane_scratch(means.shape[0])
    XL = np.empty((7, L))
    G = np.empty(L, dtype=np.bool_)
    normals_lanes(key, 0, S, Z)
    KL._lane_params(Z, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
    KL._lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, E, P, W)
    acc = 0
    for g0 in range(0, n, L):
        if stage & 1:
            normals_lanes(key, g0, S, Z)
        if stage & 2:
            KL._lane_params(Z, E, means, codes, lpar, ldiag, orow, ocol, oval, nonnormal)
        if stage & 4:
            KL._lane_pose(kinds, vals, c0, s0, pmap, cidx, consts, E, P, W)
        if stage & 8:
            contains_lanes(dcodes, dparams, P, F)
            for l in range(L):
                acc += F[2, l]
        if stage & 16:
            KL._lane_linear_inside(J, E, XL, G, qM, qo, qptr, rG, rlo, rhi)
            for l in range(L):
                acc += G[l]
    return acc + Z[0, 0] + E[0, 0] + P[0, 0]


def profile_stages(cp, key):
    """ns/sample (one thread, CPU time) of each stage of the fused kernel's lane loop."""
    n = 1 << 20
    args = (np.uint64(key), *cp.args())
    stages = (("normals (24 per sample, 1024-layer ziggurat, counter stream)", 1), ("L z + laws", 2),
              ("exact chain (12 rotations, 12 translations, 2 constants)", 4), ("membership", 8),
              ("first-order membership (cv: J e, 6 x 24)", 16))
    _stages(31, 64, *args)  # compile
    out = []
    for name, bit in stages:
        out.append((name, cpu_best(lambda: _stages(bit, n, *args)) / n * 1e9))
    return out


def best(f, repeat=3):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def main():
    print("kinrel Monte Carlo benchmark (this machine, one run)")
    pm = fanuc_problem("medium")
    # --- 1. throughput
    cp = K.compile_errors(pm)
    key, _ = seed_key(1)
    K.count_inside(cp, key, 0, 4096)  # compile
    Nk, Nn = 1 << 22, 1 << 16
    nthreads = numba.get_num_threads()
    # interleaved rounds: kinrel and NumPy timed back to back in each, so that a change of load
    # on the machine (other virtual machines on the host) hits both; the best of each over the rounds
    tk = tn = t1 = np.inf
    ratios = []
    for _ in range(ROUNDS):
        k_, c = best(lambda: K.count_inside(cp, key, 0, Nk).sum(axis=0), repeat=2)
        n_, rn = best(lambda: numpy_mc(pm, Nn), repeat=1)
        numba.set_num_threads(1)
        t1 = min(t1, best(lambda: K.count_inside(cp, key, 0, Nk // 4), repeat=1)[0])
        numba.set_num_threads(nthreads)
        tk, tn = min(tk, k_), min(tn, n_)
        ratios.append((n_ / Nn) / (k_ / Nk))
    tl, _ = best(lambda: K.count_inside(cp, key, 0, Nk // 4, linear=True))
    ns_k, ns_n = tk / Nk * 1e9, tn / Nn * 1e9
    print("\n1. exact sampling + FK + membership, FANUC 7L medium, insertion tolerance (24 errors)")
    print(f"   kinrel fused kernel : {ns_k:8.1f} ns/sample  (N = {Nk:,}, {nthreads} threads, R = {c[0] / c[3]:.5f};"
          f" position part {c[4] / c[3]:.5f}, orientation part {c[5] / c[3]:.5f}, same samples)")
    print(f"     one thread        : {t1 / (Nk // 4) * 1e9:8.1f} ns/sample;"
          f" with the first-order control variate ({nthreads} threads): {tl / (Nk // 4) * 1e9:.1f} ns/sample")
    print(f"   plain NumPy         : {ns_n:8.1f} ns/sample  (N = {Nn:,}, R = {rn:.5f})")
    print(f"   throughput ratio    : {ns_n / ns_k:8.1f}x  (best against best over {ROUNDS} interleaved rounds;"
          f" per round {min(ratios):.1f}x to {max(ratios):.1f}x, median {np.median(ratios):.1f}x)")
    numba.set_num_threads(1)
    t1c = cpu_best(lambda: K.count_inside(cp, key, 0, Nk // 4)) / (Nk // 4) * 1e9
    tlc = cpu_best(lambda: K.count_inside(cp, key, 0, Nk // 4, linear=True)) / (Nk // 4) * 1e9
    stages = profile_stages(cp, key)
    numba.set_num_threads(nthreads)
    print(f"   where the time goes, one thread, CPU time: fused kernel {t1c:.1f} ns/sample ({tlc:.1f} with the cv)")
    for name, ns in stages:
        print(f"     {name:58s} {ns:6.1f} ns/sample")
    rej = 1.0 - float(np.mean(ZIG_R))
    print(f"     (the ziggurat's fast path rejects {100 * rej:.2f} % of draws: {24 * rej:.2f} slow-path normals per sample)")
    # --- 2. time to +-5e-4
    print("\n2. time to a 95% half-width of 5e-4 (kinrel 'auto' vs plain NumPy MC)")
    z = 1.959963984540054
    for cfg in ("compact", "medium", "extended"):
        p = fanuc_problem(cfg)
        estimate(p, "auto", seed=11, samples=None, baselines=False, max_samples=1 << 16)  # compile/warm
        t = time.perf_counter()
        r = estimate(p, "auto", seed=12, ci_half_width=5e-4, baselines=False)
        tka = time.perf_counter() - t
        R = r.reliability
        n_np = z * z * R * (1 - R) / 5e-4**2
        t_np = n_np * ns_n * 1e-9
        print(
            f"   {cfg:9s} R = {R:.5f} [{r.ci[0]:.5f}, {r.ci[1]:.5f}] via {r.details['auto']['method_used']}"
            f" (N = {r.samples:,}, VRF = {r.details.get('variance_reduction', float('nan')):.3g}): {tka:.3f} s;"
            f" NumPy MC needs N = {n_np:,.0f} -> {t_np:.1f} s; ratio {t_np / tka:.0f}x;"
            f" R_position = {r.position_reliability:.5f}, R_orientation = {r.orientation_reliability:.5f};"
            f" first-order R = {r.details.get('first_order', float('nan')):.5f},"
            f" bias exact - first order = {r.details.get('first_order_bias', float('nan')):+.2e}"
        )
    # --- 2b. the shipped study (its own sigmas, tool and targets)
    from pathlib import Path

    from kinrel.reliability import problems
    from kinrel.study.files import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "examples" / "fanuc_lrmate200id7l_insertion.toml")
    print(f"\n2b. the same on {study.name} (NumPy cost per sample from part 1)")
    for p in problems(study):
        estimate(p, "auto", seed=11, baselines=False, max_samples=1 << 16)  # compile/warm
        t = time.perf_counter()
        r = estimate(p, "auto", seed=12, ci_half_width=5e-4, baselines=False)
        tka = time.perf_counter() - t
        R = r.reliability
        n_np = z * z * R * (1 - R) / 5e-4**2
        t_np = n_np * ns_n * 1e-9
        print(f"   {p.name:9s} R = {R:.5f} [{r.ci[0]:.5f}, {r.ci[1]:.5f}] via {r.details['auto']['method_used']}"
              f" (N = {r.samples:,}): {tka:.3f} s; NumPy MC needs N = {n_np:,.0f} -> {t_np:.1f} s;"
              f" ratio {t_np / tka:.0f}x; exact - first order = {r.details.get('first_order_bias', float('nan')):+.2e}")
    # --- 3. planar 2R ppm
    m2 = get_robot("planar_2r")
    em2 = ErrorModel.from_spec(
        m2, sigma={"a_1": 0.2e-3, "a_2": 0.2e-3, "theta_1": np.radians(0.05 / 60), "theta_2": np.radians(0.07)}
    )
    ppm = Problem(em2, m2.configuration("table9"), D.circle(1.65e-3), "ppm")
    estimate(ppm, "is", seed=1, samples=512)  # compile
    t = time.perf_counter()
    r = estimate(ppm, "is", seed=5, rel_ci=0.1)
    tp = time.perf_counter() - t
    lo, hi = 1 - r.ci[1], 1 - r.ci[0]
    print("\n3. planar 2R ppm example (circle r = 1.65 mm), directional IS to +-10 %")
    print(f"   p_f = {r.failure_probability:.4g}  95% [{lo:.4g}, {hi:.4g}]  in {tp:.3f} s"
          f"  ({r.details['directions']:,} directions, {r.samples:,} model evaluations, ESS {r.details['effective_sample_size']:.0f})")
    f = estimate(ppm, "form", seed=1)
    s = estimate(ppm, "sorm", seed=1)
    print(f"   FORM single point {f.details['pf_single_point']:.3g}, FORM over {len(f.details['design_points'])} design points"
          f" {f.details['pf_series_sum']:.3g}, SORM (Tvedt) {s.failure_probability:.3g}; single design point applies:"
          f" {f.details['single_design_point_applies']}")
    # --- 4. Table 9
    t9 = Problem(em2, m2.configuration("table9"), D.circle(0.7e-3), "table9")
    r = estimate(t9, "mc", seed=9, ci_half_width=5e-4, baselines=False)
    inside = r.ci[0] - r.details["first_order_error"] <= r.details["first_order"] <= r.ci[1] + r.details["first_order_error"]
    print("\n4. Table 9 (circle r = 0.7 mm)")
    print(f"   MC R = {r.reliability:.5f} [{r.ci[0]:.5f}, {r.ci[1]:.5f}] (N = {r.samples:,}); analytic first order"
          f" {r.details['first_order']:.5f}; analytic inside the MC interval: {inside}")
    c = estimate(t9, "cv", seed=9, ci_half_width=1e-4, baselines=False)
    print(f"   CV R = {c.reliability:.5f} [{c.ci[0]:.5f}, {c.ci[1]:.5f}] (N = {c.samples:,}, VRF {c.details['variance_reduction']:.0f});"
          f" exact - first order = {c.details['first_order_bias']:+.2e} (significant: {c.details['first_order_bias_significant']})")

    # --- 5. where the first-order model breaks down: the shipped study with 20x larger errors
    print("\n5. nonlinearity: shipped study, every sigma x 20, tolerance x 20 (cylinder r = 20 mm, h = 40 mm; +-3 deg)")
    big = study.errors.scaled(20.0)
    dom20 = D.Product(D.Cylinder(20e-3, 40e-3, "tool_z"), D.AngleBox(np.radians([3.0, 3.0, 3.0])))
    for p in problems(study):
        r = estimate(Problem(big, p.q, dom20, p.name), "mc", seed=1, ci_half_width=1e-3, baselines=False)
        print(f"   {p.name:9s} MC R = {r.reliability:.5f} [{r.ci[0]:.5f}, {r.ci[1]:.5f}]  first order {r.details['first_order']:.5f}"
              f"  exact - first order = {r.details['first_order_bias']:+.2e}"
              f" ({'significant' if r.details['first_order_bias_significant'] else 'not significant'})")


if __name__ == "__main__":
    main()
