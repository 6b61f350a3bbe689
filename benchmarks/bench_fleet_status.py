"""``kinrel fleet status`` over a synthetic fleet of 1000 robots × 5 years of weekly checks (SQLite).

The fleet is :func:`kinrel.fleet.synthetic_fleet` (``--seed``, default 0; SYNTHETIC data): 1000
robots with the study examples/fleet/lrmate_cell.toml, weekly checks for 5 years (260 000
checks), their calibrations and failures. The benchmark loads it into a fresh SQLite file
(timed: add-robot, calibrations, the two imports), then times

* ``kinrel fleet status DB --json`` as a whole process (warm Numba cache: run once before),
* :func:`kinrel.fleet.fleet_status` in this process (second call: set-up and caches done),
* and, as the reference in the same run, :func:`kinrel.fleet.load_fleet` alone (reading the
  rows the status needs), printing status / read.

Run: .venv/bin/python benchmarks/bench_fleet_status.py [--robots 1000] [--years 5] [--seed 0] [--keep DIR]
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
STUDY = ROOT / "examples" / "fleet" / "lrmate_cell.toml"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1000)
    ap.add_argument("--years", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", default=None, help="folder to keep the database and CSV files in")
    ap.add_argument("--reuse", action="store_true", help="with --keep: time the database already there (same options)")
    a = ap.parse_args()
    from kinrel.fleet import fleet_status, init_db, load_fleet, open_db
    from kinrel.fleet.synthetic import load_synthetic_fleet, synthetic_fleet

    folder = a.keep or tempfile.mkdtemp(prefix="kinrel-fleet-")
    os.makedirs(folder, exist_ok=True)
    db = os.path.join(folder, "fleet.db")
    if a.reuse and os.path.exists(db):
        eng = open_db(db)
        print(f"reusing {db}", flush=True)
    else:
        if os.path.exists(db):
            os.remove(db)
        t = time.perf_counter()
        fl = synthetic_fleet(a.robots, years=a.years, seed=a.seed)
        t_gen = time.perf_counter() - t
        init_db(db)
        eng = open_db(db)
        t = time.perf_counter()
        n = load_synthetic_fleet(eng, fl, study=STUDY, folder=folder)
        t_load = time.perf_counter() - t
        print(f"synthetic fleet (seed {a.seed}): {n['robots']} robots, {n['checks']} checks, {n['calibrations']} "
              f"calibrations, {n['failures']} failures; generated in {t_gen:.1f} s, stored in {t_load:.1f} s ({folder})",
              flush=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [sys.executable, "-m", "kinrel.cli", "fleet", "status", db, "--json"]
    subprocess.run(cmd, env=env, capture_output=True, check=True)  # warm-up: Numba cache, OS file cache
    t = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    t_cli = time.perf_counter() - t
    doc = json.loads(out)
    fleet_status(eng)  # in-process warm-up
    t = time.perf_counter()
    st = fleet_status(eng)
    t_status = time.perf_counter() - t
    t = time.perf_counter()
    load_fleet(eng)
    t_read = time.perf_counter() - t
    kinds = {}
    for r in st.robots:
        for al in r.alerts:
            kinds[al.kind] = kinds.get(al.kind, 0) + 1
    print(f"kinrel fleet status --json (whole process, warm cache): {t_cli:.2f} s; {doc['n_alerts']} of {doc['n_robots']} robots "
          f"with alerts {kinds}")
    print(f"fleet_status in process: {t_status:.2f} s; reading the rows alone (load_fleet): {t_read:.2f} s; "
          f"status / read = {t_status / t_read:.2f}")
    if st.shared_intensity is not None:
        print("failures: " + st.shared_intensity.conclusion())
    eng.dispose()
    return 0


if __name__ == "__main__":
    sys.exit(main())
