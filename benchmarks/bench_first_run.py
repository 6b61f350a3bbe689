"""First run on a fresh install: the Numba compilation on the path ``assess`` analytic + mc + cv.

Run: .venv/bin/python benchmarks/bench_first_run.py [--repeat N] [--keep DIR]

Two fresh processes each run, on the shipped insertion study, ``assess`` with ``analytic``,
then ``mc`` and ``cv`` (to a half-width of 2e-3), with ``NUMBA_CACHE_DIR`` set to a new
empty directory: the first process compiles everything the path uses (cold cache, what a
user meets once after installing), the second loads it from that cache (warm). For each
method it prints the set-up the results report (``setup_s``: loading or compiling kernels,
rules, compiling the problem — summed over the three targets) and the process's Numba
compile time (the ``numba:compile`` event), then the whole-process wall times, with the
compile's CPU time (the compiling thread's: robust when other work shares the machine) and
the process CPU time. ``--repeat N`` runs N cold processes. Issue goal: total compilation
on this path <= 15 s on 2 cores. Per function: ``benchmarks/profile_compile.py``.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from numba.core import event
compile_s = [0.0]
compile_cpu = [0.0]
class L(event.Listener):
    depth = 0
    def on_start(self, ev):
        if self.depth == 0:
            self.t = time.perf_counter()
            self.c = time.thread_time()
        self.depth += 1
    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            compile_s[0] += time.perf_counter() - self.t
            compile_cpu[0] += time.thread_time() - self.c
event.register("numba:compile", L())
cpu0 = time.process_time()
from kinrel.reliability import assess
from kinrel.study.files import load_study
study = load_study(sys.argv[1])
out = {"import_s": time.perf_counter() - t0, "methods": {}}
for m, opts in (("analytic", {}), ("mc", {"ci_half_width": 2e-3}), ("cv", {"ci_half_width": 2e-3})):
    c0, t = compile_s[0], time.perf_counter()
    rs = assess(study, method=m, **opts)
    out["methods"][m] = {"wall_s": time.perf_counter() - t, "setup_s": sum(r.setup_s for r in rs),
                         "elapsed_s": sum(r.elapsed_s for r in rs), "numba_compile_s": compile_s[0] - c0}
out["numba_compile_s"] = compile_s[0]
out["numba_compile_cpu_s"] = compile_cpu[0]
out["process_cpu_s"] = time.process_time() - cpu0
out["wall_s"] = time.perf_counter() - t0
print(json.dumps(out))
"""


def run(cache_dir: str) -> tuple[dict, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    study = str(ROOT / "examples" / "fanuc_lrmate200id7l_insertion.toml")
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", CHILD, study], cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"child failed ({r.returncode}): {r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1]), wall


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", metavar="DIR", help="use (and keep) this cache directory instead of a temporary one")
    ap.add_argument("--repeat", type=int, default=1, metavar="N",
                    help="N cold processes (each with a new cache), their compile times printed; the last is tabled")
    args = ap.parse_args(argv)
    if args.keep and args.repeat > 1:
        raise SystemExit("--keep: one run only (--repeat 1)")
    colds = []
    for _ in range(max(args.repeat, 1)):
        with tempfile.TemporaryDirectory(prefix="kinrel-numba-cache-") as tmp:
            cache = args.keep or tmp
            if args.keep and any(pathlib.Path(cache).iterdir() if pathlib.Path(cache).exists() else ()):
                raise SystemExit(f"--keep {cache}: expected an empty or new directory")
            cold, cold_wall = run(cache)
            colds.append((cold, os.getloadavg()[0]))
            warm, warm_wall = run(cache)
    print(f"first run vs cached run, NUMBA_CACHE_DIR empty then filled; {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}")
    if len(colds) > 1:
        print("  cold runs, Numba compilation (wall / CPU of the compiling thread, load average): " + "; ".join(
            f"{c['numba_compile_s']:.1f} / {c['numba_compile_cpu_s']:.1f} s ({la:.1f})" for c, la in colds))
    print(f"  {'':10s} {'cold set-up':>12s} {'cold compile':>13s} {'warm set-up':>12s} {'work (warm)':>12s}")
    for m, c in cold["methods"].items():
        w = warm["methods"][m]
        print(f"  {m:10s} {c['setup_s']:11.2f}s {c['numba_compile_s']:12.2f}s {w['setup_s']:11.3f}s {w['elapsed_s']:11.3f}s")
    print(f"  Numba compilation, whole cold process (imports included): {cold['numba_compile_s']:.2f} s"
          f" (CPU {cold['numba_compile_cpu_s']:.2f} s; goal <= 15 s); warm process: {warm['numba_compile_s']:.2f} s;"
          f" process CPU cold {cold['process_cpu_s']:.2f} s, warm {warm['process_cpu_s']:.2f} s")
    print(f"  whole process: cold {cold_wall:.2f} s, warm {warm_wall:.2f} s")


if __name__ == "__main__":
    main()
