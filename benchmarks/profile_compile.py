"""Where the cold Numba compilation of ``assess`` analytic + mc + cv goes: per function, per signature, per pass.

Run: .venv/bin/python benchmarks/profile_compile.py [--top 15] [--json FILE] [--repeat N]

A fresh process with an empty ``NUMBA_CACHE_DIR`` runs ``assess`` of the shipped insertion
study with ``analytic``, ``mc`` and ``cv`` (half-width 2e-3), the path of
``bench_first_run.py``, and times every ``Dispatcher.compile`` call that compiles (a
cache miss): from the start of type inference to the cache file written (the object code
emitted for it included), wall clock and the thread's CPU time. Compiling a caller
compiles its callees inside it (type inference asks for their signatures), so each
function's *exclusive* time is its own minus that of the compilations nested in it. The
tables:

* the top functions by exclusive CPU time, with the number of signatures compiled for
  each (more than one: the same code compiled again for other argument types);
* every function compiled for more than one signature, with the signatures;
* the compiler passes (type inference, lowering with LLVM's optimisation, parfor
  passes...), exclusive of nested compilations;
* totals: Numba's compile time, the compiler-lock time (what ``setup_s`` counts), the
  process CPU time, the load average.

CPU times are the robust measure on a shared machine: a busy neighbour stretches the wall
clock, not the CPU time of a single-threaded compile.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
from collections import defaultdict
cpu0 = time.process_time()
from numba.core import event, dispatcher

stack = []          # frames: [kind, key, wall0, cpu0, nested-compile wall, cpu, nested-anything wall, cpu]
fn = defaultdict(lambda: {"excl_wall": 0.0, "excl_cpu": 0.0, "incl_cpu": 0.0, "sigs": [], "step": None})
passes = defaultdict(lambda: [0.0, 0.0])
fn_passes = defaultdict(lambda: defaultdict(float))   # function -> pass -> exclusive CPU
totals = {"compile_wall": 0.0, "compile_cpu": 0.0, "lock_wall": 0.0}
step = ["import"]

def push(kind, key):
    stack.append([kind, key, time.perf_counter(), time.thread_time(), 0.0, 0.0, 0.0, 0.0])

def pop():
    # a function's exclusive time: its own minus the compilations nested in it (through its
    # passes, not through another compilation); a pass's: its own minus anything nested
    kind, key, w0, c0, fw, fc, aw, ac = stack.pop()
    w, c = time.perf_counter() - w0, time.thread_time() - c0
    if stack:
        stack[-1][4] += w if kind == "fn" else fw
        stack[-1][5] += c if kind == "fn" else fc
        stack[-1][6] += w
        stack[-1][7] += c
    return kind, key, w, c, w - (fw if kind == "fn" else aw), c - (fc if kind == "fn" else ac)

_orig = dispatcher.Dispatcher.compile
def compile(self, sig):
    # a miss only: a signature compiled already, or one on disk, is not a compilation
    args, _ = dispatcher.sigutils.normalize_signature(sig)
    if tuple(args) in self.overloads:
        return _orig(self, sig)
    name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
    outer = not any(f[0] == "fn" for f in stack)
    push("fn", name)
    misses = sum(self._cache_misses.values())
    try:
        return _orig(self, sig)
    finally:
        kind, key, w, c, ew, ec = pop()
        if sum(self._cache_misses.values()) == misses:   # loaded from the cache after all
            if stack: stack[-1][4] -= w; stack[-1][5] -= c  # (its time stays the caller's own)
        else:
            d = fn[name]
            d["excl_wall"] += ew; d["excl_cpu"] += ec; d["incl_cpu"] += c
            d["sigs"].append(", ".join(str(a) for a in args))
            d["step"] = d["step"] or step[0]
            if outer:
                totals["compile_wall"] += w; totals["compile_cpu"] += c
dispatcher.Dispatcher.compile = compile

# LLVM's share: function passes (as each function is lowered), module passes (a library's
# final module, its callees linked in, optimised again) and machine code (MCJIT emission)
from numba.core import codegen as _cg

llvm = {"function_passes": 0.0, "module_passes": 0.0, "machine_code": 0.0}
def _timed(cls, name, key):
    orig = getattr(cls, name)
    def wrapper(*a, **k):
        c = time.thread_time()
        try:
            return orig(*a, **k)
        finally:
            llvm[key] += time.thread_time() - c
    setattr(cls, name, wrapper)
_timed(_cg.CPUCodeLibrary, "_optimize_functions", "function_passes")
_timed(_cg.CPUCodeLibrary, "_optimize_final_module", "module_passes")
_timed(_cg.JitEngine, "finalize_object", "machine_code")

class Passes(event.Listener):
    def on_start(self, ev):
        push("pass", ev.data["name"].split(" [")[0])
    def on_end(self, ev):
        kind, key, w, c, ew, ec = pop()
        passes[key][0] += ew; passes[key][1] += ec
        owner = next((f[1] for f in reversed(stack) if f[0] == "fn"), None)
        if owner is not None:
            fn_passes[owner][key] += ec
event.register("numba:run_pass", Passes())

class Lock(event.Listener):
    depth = 0
    def on_start(self, ev):
        if self.depth == 0: self.t = time.perf_counter()
        self.depth += 1
    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0: totals["lock_wall"] += time.perf_counter() - self.t
event.register("numba:compiler_lock", Lock())

per_step = {}
if sys.argv[1] == "--python":
    step[0] = "code"
    exec(sys.argv[2])
    per_step["code"] = {"compile_cpu": totals["compile_cpu"]}
else:
    from kinrel.reliability import assess
    from kinrel.study.files import load_study
    study = load_study(sys.argv[1])
    for m, opts in (("analytic", {}), ("mc", {"ci_half_width": 2e-3}), ("cv", {"ci_half_width": 2e-3})):
        step[0] = m
        c0 = totals["compile_cpu"]
        rs = assess(study, method=m, **opts)
        per_step[m] = {"compile_cpu": totals["compile_cpu"] - c0, "R": [r.reliability for r in rs]}
for name, d in fn.items():
    d["passes"] = dict(sorted(fn_passes[name].items(), key=lambda kv: -kv[1])[:4])
print(json.dumps({"functions": fn, "passes": passes, "totals": totals, "llvm": llvm, "steps": per_step,
                  "process_cpu": time.process_time() - cpu0}))
"""


def profile_once(code: str | None = None) -> dict:
    """One cold process: the profile as a dict (see the module notes); ``code``: Python run instead of the path."""
    study = str(ROOT / "examples" / "fanuc_lrmate200id7l_insertion.toml")
    argv = ["--python", code] if code else [study]
    with tempfile.TemporaryDirectory(prefix="kinrel-numba-cache-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        r = subprocess.run([sys.executable, "-c", CHILD, *argv], cwd=ROOT, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"child failed ({r.returncode}): {r.stderr[-3000:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["load_average"] = os.getloadavg()[0]
    return out


def report(p: dict, top: int) -> None:
    fns = p["functions"]
    t = p["totals"]
    what = "the given code" if "code" in p["steps"] else "assess analytic + mc + cv"
    print(f"cold compile of {what}; load average {p['load_average']:.1f}, {os.cpu_count()} cores")
    print(f"  Numba compile: {t['compile_wall']:.2f} s wall, {t['compile_cpu']:.2f} s CPU; compiler lock "
          f"{t['lock_wall']:.2f} s wall; process CPU {p['process_cpu']:.2f} s; functions {len(fns)}, "
          f"signatures {sum(len(d['sigs']) for d in fns.values())}")
    print("  per step (CPU): " + ", ".join(f"{m} {s['compile_cpu']:.2f} s" for m, s in p["steps"].items()))
    if "llvm" in p:
        lv = p["llvm"]
        print(f"  LLVM (CPU): function passes {lv['function_passes']:.2f} s, module passes (callees linked in, "
              f"optimised again) {lv['module_passes']:.2f} s, machine code {lv['machine_code']:.2f} s; "
              f"the rest ({t['compile_cpu'] - sum(lv.values()):.2f} s) is Numba's own (typing, lowering, inlining)")
    print(f"\n  top {top} by exclusive CPU time")
    print(f"  {'function':70s} {'sigs':>4s} {'excl CPU':>9s} {'excl wall':>9s} {'incl CPU':>9s}  step")
    rows = sorted(fns.items(), key=lambda kv: -kv[1]["excl_cpu"])
    for name, d in rows[:top]:
        print(f"  {name[-70:]:70s} {len(d['sigs']):4d} {d['excl_cpu']:8.2f}s {d['excl_wall']:8.2f}s "
              f"{d['incl_cpu']:8.2f}s  {d['step']}")
        print(f"  {'':6s}" + ", ".join(f"{k} {v:.2f}" for k, v in d.get("passes", {}).items()))
    rest = sum(d["excl_cpu"] for _, d in rows[top:])
    print(f"  {'(the other ' + str(max(len(rows) - top, 0)) + ')':70s} {'':4s} {rest:8.2f}s")
    dups = [(n, d) for n, d in rows if len(d["sigs"]) > 1]
    print(f"\n  functions compiled for more than one signature: {len(dups)}")
    for name, d in dups:
        print(f"  {name} ({d['excl_cpu']:.2f} s)")
        for s in d["sigs"]:
            print(f"      ({s})")
    print("\n  compiler passes, exclusive of nested compilations (CPU)")
    ps = sorted(p["passes"].items(), key=lambda kv: -kv[1][1])
    for name, (w, c) in ps[:12]:
        print(f"  {name:50s} {c:8.2f}s")
    other = sum(c for _, (w, c) in ps[12:])
    outside = t["compile_cpu"] - sum(c for _, (w, c) in ps)
    print(f"  {'(other passes)':50s} {other:8.2f}s")
    print(f"  {'(outside passes: cache writes, object code)':50s} {outside:8.2f}s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=15, help="functions listed (default 15)")
    ap.add_argument("--json", metavar="FILE", help="also write the (last) profile to FILE")
    ap.add_argument("--repeat", type=int, default=1, help="cold processes; the totals of each are printed")
    ap.add_argument("--python", metavar="CODE", help="profile this Python code instead of the assess path")
    args = ap.parse_args(argv)
    runs = [profile_once(args.python) for _ in range(max(args.repeat, 1))]
    report(runs[-1], args.top)
    if len(runs) > 1:
        print("\n  totals of each run: " + "; ".join(
            f"{r['totals']['compile_cpu']:.1f} s CPU / {r['totals']['compile_wall']:.1f} s wall (load {r['load_average']:.1f})"
            for r in runs))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(runs[-1], indent=1))


if __name__ == "__main__":
    main()
