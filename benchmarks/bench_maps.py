"""Maps, trajectories and Dask scale-out: times and ratios measured in one run.

Problem: examples/fanuc_lrmate200id7l_insertion.toml (error model and tolerance), theta2 x
theta3 grid around the "medium" target, J2 and J3 over [-60, 90] deg.

1. 200 x 200 analytic map (vectorised) vs a plain per-cell loop (``estimate(Problem,
   "analytic")`` cell by cell: NumPy + the single-pose engine), timed on a subset and
   scaled to the grid.
2. 200 x 200 Monte-Carlo-corrected map at +-1e-3 per cell (control variate, one fused
   kernel over the cells) vs per-cell ``estimate(Problem, "cv", ci_half_width=1e-3)``
   (same method, one call per cell), timed on a subset and scaled.
3. A 1000-point path at +-1e-3 per point (cv), and the whole-operation probability.
4. Dask: the same cv map on a LocalCluster of 1 and 2 worker processes (cluster started
   before timing; the start-up is reported separately).
5. Kill and resume: ``kinrel map --out DIR`` in a subprocess is killed after some chunks
   are written, then resumed; chunk computations are counted from the run records.

Run: .venv/bin/python benchmarks/bench_maps.py [--quick]
"""
import json
import logging
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from kinrel._core.timing import timed
from kinrel.geometry.rotations import make_transform, wpr_to_matrix
from kinrel.reliability import Problem, estimate
from kinrel.study.files import load_study
from kinrel.workspace import Execution, maps, paths
from kinrel.workspace import trajectory as tj

ROOT = Path(__file__).resolve().parent.parent
DEG = math.pi / 180
QUICK = "--quick" in sys.argv
N = 60 if QUICK else 200
RANGES = ((-60 * DEG, 90 * DEG), (-60 * DEG, 90 * DEG))


def main():
    study = load_study(ROOT / "examples/fanuc_lrmate200id7l_insertion.toml")
    E, D, q = study.errors, study.tolerance, study.target("medium").q
    print(f"machine: {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f} at start")
    # warm-up (JIT caches)
    maps.joint_map(E, D, q, (2, 3), RANGES, (8, 8), method="cv", seed=1)

    # 1. analytic
    m, t_map = timed(maps.joint_map, E, D, q, (2, 3), RANGES, (N, N))
    cells = np.argwhere(m.reachable)
    sub = cells[np.random.default_rng(0).choice(len(cells), 200, replace=False)]
    t0 = time.perf_counter()
    for i, j in sub:
        r = estimate(Problem(E, m.q[i, j], D), "analytic")
        assert abs(r.reliability - m.reliability[i, j]) < 1e-12
    t_loop = (time.perf_counter() - t0) / len(sub) * m.reachable.sum()
    print(f"\n1. analytic map {N}x{N} ({m.reachable.sum()} reachable cells): {t_map:.2f} s "
          f"(target <= 5 s); R in [{np.nanmin(m.reliability):.4f}, {np.nanmax(m.reliability):.4f}]")
    print(f"   per-cell loop estimate(Problem, 'analytic'): {t_loop:.1f} s (scaled from {len(sub)} cells) "
          f"-> vectorised is {t_loop / t_map:.0f}x faster; values identical on the subset")

    # 2. Monte-Carlo corrected
    mc, t_cv = timed(maps.joint_map, E, D, q, (2, 3), RANGES, (N, N), method="cv", ci_half_width=1e-3, seed=1)
    reach = mc.reachable
    ns = mc.samples[reach]
    print(f"\n2. cv map {N}x{N} at +-1e-3: {t_cv:.1f} s (target <= 60 s); samples per cell: mean {ns.mean():.0f}, "
          f"min {ns.min()}, max {ns.max()}; total {ns.sum() / 1e6:.1f} M; largest half-width "
          f"{np.nanmax(mc.half_width):.2e}; max |R_cv - R_analytic| = {np.nanmax(np.abs(mc.reliability - mc.analytic)):.2e}")
    print(f"   throughput {ns.sum() / t_cv / 1e6:.2f} M exact samples/s; the floor: a certified +-1e-3 needs >= 3840 "
          "samples per cell even when no sample disagrees with the first-order model")
    sub = cells[np.random.default_rng(1).choice(len(cells), 10, replace=False)]
    t0 = time.perf_counter()
    n_cv = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i, j in sub:
            rr = estimate(Problem(E, mc.q[i, j], D), "cv", ci_half_width=1e-3, seed=1, baselines=False)
            n_cv.append(rr.samples)
    t_cvloop = (time.perf_counter() - t0) / len(sub) * reach.sum()
    print(f"   per-cell estimate(Problem, 'cv'): {t_cvloop:.0f} s (scaled from {len(sub)} cells) -> batched is "
          f"{t_cvloop / t_cv:.1f}x faster (that estimator used {np.mean(n_cv):.0f} samples per cell on average)")

    # 3. trajectory
    W = np.array([make_transform(wpr_to_matrix([math.pi, 0, 0]), [0.45, -0.25, 0.25]),
                  make_transform(wpr_to_matrix([math.pi, 0, 40 * DEG]), [0.65, 0.2, 0.35])])
    P = paths.make_path(W, points=1000)
    res, t_tr = timed(tj.trajectory_reliability, E, D, P, method="cv", ci_half_width=1e-3, seed=1, operation=False)
    print(f"\n3. 1000-point path at +-1e-3 per point (branch DP + cv): {t_tr:.2f} s (target <= 10 s; paper 10.8 min); "
          f"min R {res.reliability.min():.4f}, max half-width {res.half_width.max():.2e}")
    op, t_op = timed(tj.operation_reliability, E, D, res.path.q, draws=4096, seed=1)
    print(f"   whole operation (static errors, 4096 draws x 1000 points, exact kinematics): {t_op:.2f} s, "
          f"P(all) = {op.reliability:.4f} [{op.ci[0]:.4f}, {op.ci[1]:.4f}] vs min_k R_k = {res.reliability.min():.4f} "
          f"and product of marginals {op.product_of_marginals:.3g}")

    # 4. Dask scaling
    from dask.distributed import LocalCluster

    n4 = 40 if QUICK else 80
    times = {}
    by200 = Execution(chunk_size=200)
    ref = maps.joint_map(E, D, q, (2, 3), RANGES, (n4, n4), method="cv", seed=2, execution=by200)
    _, t_single = timed(maps.joint_map, E, D, q, (2, 3), RANGES, (n4, n4), method="cv", seed=2, execution=by200)
    for w in (1, 2):
        t0 = time.perf_counter()
        cl = LocalCluster(n_workers=w, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                          silence_logs=logging.ERROR)
        t_start = time.perf_counter() - t0
        on_cluster = Execution(scheduler=cl.scheduler_address)
        maps.joint_map(E, D, q, (2, 3), RANGES, (4, 4), method="cv", seed=2, execution=on_cluster)  # JIT load
        mm, t = timed(maps.joint_map, E, D, q, (2, 3), RANGES, (n4, n4), method="cv", seed=2,
                      execution=Execution(chunk_size=200, scheduler=cl.scheduler_address))
        cl.close()
        same = all(np.array_equal(getattr(mm, k), getattr(ref, k), equal_nan=True) for k in ref.ARRAYS)
        times[w] = t
        print(f"\n4. cv map {n4}x{n4} ({math.ceil(n4 * n4 / 200)} chunks) on LocalCluster({w} worker"
              f"{'s' if w > 1 else ''}): {t:.2f} s (cluster start {t_start:.1f} s); bitwise equal to single process: {same}")
    print(f"   single process (Numba threads): {t_single:.2f} s; speed-up 1 -> 2 workers: {times[1] / times[2]:.2f}x")

    # 5. kill and resume
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cli = ["-c", "import sys, kinrel.cli as c; c._COMMANDS += tuple(n for n in ('map',) if n not in c._COMMANDS); "
               "sys.exit(c.main(sys.argv[1:]))"]
        args = ["map", str(ROOT / "examples/fanuc_lrmate200id7l_map.toml"), "--size", str(n4), str(n4), "--method", "cv",
                "--seed", "3", "--chunk-size", "200", "--out", str(out)]
        p = subprocess.Popen([sys.executable, *cli, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        chunks = out / "chunks"
        t0 = time.time()
        while time.time() - t0 < 300 and len(list(chunks.glob("chunk_*.npz"))) < 4 if chunks.exists() else True:
            time.sleep(0.05)
            if p.poll() is not None:
                break
        p.send_signal(signal.SIGKILL)
        p.wait()
        before = {f.name: f.stat().st_mtime_ns for f in chunks.glob("chunk_*.npz")}
        r = subprocess.run([sys.executable, *cli, *args, "--resume", "--json"], capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(f"resume failed: {r.stderr}")
        d = json.loads(r.stdout)["metadata"]
        after = {f.name: f.stat().st_mtime_ns for f in chunks.glob("chunk_*.npz")}
        untouched = all(after[k] == v for k, v in before.items())
        recomputed = [c for c in d["computed_chunk_ids"] if f"chunk_{c:06d}.npz" in before]
        print(f"\n5. kill and resume: killed after {len(before)} of {d['chunks']} chunks were written; the resumed run "
              f"loaded {d['chunks_loaded']}, computed {d['chunks_computed']} (recomputed finished chunks: "
              f"{len(recomputed)}); finished chunk files untouched: {untouched}")
        # the reference: the same command, not interrupted (the study's map applies the robot's
        # keep-out, which an in-process joint_map without keep_out would not)
        args_full = [a if a != str(out) else str(Path(tmp) / "full") for a in args]
        r = subprocess.run([sys.executable, *cli, *args_full, "--json"], capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(f"uninterrupted run failed: {r.stderr}")
        full = maps.ReliabilityMap.from_npz(Path(tmp) / "full" / "map.npz")
        m2 = maps.ReliabilityMap.from_npz(out / "map.npz")
        print(f"   resumed map equals an uninterrupted run of the same command: "
              f"{all(np.array_equal(getattr(full, k), getattr(m2, k), equal_nan=True) for k in full.ARRAYS)}")
    print(f"\nload average at the end {os.getloadavg()[0]:.2f} (other processes share these 2 CPUs)")


if __name__ == "__main__":
    main()
