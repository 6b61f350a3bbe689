"""Load test of ``kinrel serve`` on loopback: concurrent clients posting accuracy checks.

A fresh fleet database (SQLite file, or a new database on the PostgreSQL server of
``KINREL_TEST_POSTGRES_URL``, see .ci/start-postgres.sh) gets ``--robots`` robots; a
``kinrel serve`` subprocess serves it on 127.0.0.1 with a write token; ``--clients`` asyncio
clients (httpx) post ``--checks`` checks in all (client i to robot i mod robots, hours
increasing), each waiting for its answer before the next post, and stop when done. Then:
every post answered 201, the database holds exactly the posted (robot, hours) pairs — nothing
lost, nothing twice — and ``PRAGMA integrity_check`` passes (SQLite). Prints p50/p99/max
latency, throughput, the load average, and, as the reference in the same run, the per-write
time of :func:`kinrel.fleet.post_check` called directly (no HTTP) with the ratio.

The clients pool their connections and drop one idle for ``CLIENT_IDLE_S`` (httpx's default,
5 s); the server keeps an idle connection ``kinrel serve --keep-alive`` seconds (default 120).
With ``--keep-alive 5`` (uvicorn's own default, what ``kinrel serve`` used before) the two race:
the client reuses a connection idle just under 5 s as the server closes it, the request is
never read and the client gets a reset (httpx.ReadError). The clients do not retry: a post that
fails fails the run.

Run: .venv/bin/python benchmarks/bench_fleet_load.py [--backend sqlite|postgresql|both]
     [--clients 50] [--checks 20000] [--robots 50] [--keep-alive S] [--server-log LEVEL]
"""
from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import os
import pathlib
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOKEN = "bench-token-" + uuid.uuid4().hex
CLIENT_IDLE_S = 5.0  # httpx.Limits' default keepalive_expiry, given explicitly


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _database(backend: str, folder: str):
    from sqlalchemy import create_engine, text

    from kinrel.fleet.store import database_url

    if backend == "sqlite":
        return f"sqlite:///{folder}/load.db", lambda: None
    base = os.environ.get("KINREL_TEST_POSTGRES_URL")
    if not base:
        raise SystemExit("postgresql: set KINREL_TEST_POSTGRES_URL (bash .ci/start-postgres.sh prints it)")
    base = database_url(base)
    name = f"kinrel_load_{uuid.uuid4().hex[:10]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'CREATE DATABASE "{name}"'))

    def drop():
        with admin.connect() as c:
            c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))

    return base.rsplit("/", 1)[0] + "/" + name, drop


async def _clients(url: str, n_clients: int, n_checks: int, n_robots: int):
    import httpx

    per = [n_checks // n_clients + (1 if i < n_checks % n_clients else 0) for i in range(n_clients)]
    lat, codes = [], {}
    t0 = dt.datetime(2025, 1, 1)
    limits = httpx.Limits(max_connections=n_clients, max_keepalive_connections=n_clients, keepalive_expiry=CLIENT_IDLE_S)
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=120,
                                 headers={"Authorization": f"Bearer {TOKEN}"}) as client:
        async def one(i):
            robot = f"L{i % n_robots:03d}"
            lane = i // n_robots  # clients sharing a robot interleave their hours
            lanes = -(-n_clients // n_robots)
            answered = time.perf_counter()
            for k in range(per[i]):
                h = (k * lanes + lane + 1) * 1.0
                body = {"time": (t0 + dt.timedelta(hours=h)).isoformat(), "hours": h, "trace_mm2": 0.015 + 1e-7 * k}
                s = time.perf_counter()
                try:
                    r = await client.post(f"/api/robots/{robot}/checks", json=body)
                except httpx.HTTPError as exc:
                    now = time.perf_counter()
                    print(f"client {i}: post {k} failed after {len(lat)} answered posts in all, {now - t_start:.3f} s into "
                          f"the run, {now - s:.3f} s after it was sent, {s - answered:.3f} s after this client's previous "
                          f"answer: {exc!r} (cause {exc.__cause__!r})", file=sys.stderr, flush=True)
                    raise
                answered = time.perf_counter()
                lat.append(answered - s)
                codes[r.status_code] = codes.get(r.status_code, 0) + 1
                if r.status_code != 201:
                    print("unexpected", r.status_code, r.text[:200], file=sys.stderr)
        s = t_start = time.perf_counter()
        await asyncio.gather(*(one(i) for i in range(n_clients)))
        wall = time.perf_counter() - s
    expected = set()
    lanes = -(-n_clients // n_robots)
    for i in range(n_clients):
        for k in range(per[i]):
            expected.add((f"L{i % n_robots:03d}", (k * lanes + i // n_robots + 1) * 1.0))
    return np.array(lat), codes, wall, expected


def run(backend: str, n_clients: int, n_checks: int, n_robots: int, keep_alive: float | None = None,
        server_log: str = "warning") -> dict:
    from sqlalchemy import select

    from kinrel.fleet import schema
    from kinrel.fleet.store import add_robot, init_db, integrity_check, open_db, post_check

    with tempfile.TemporaryDirectory() as folder:
        db, drop = _database(backend, folder)
        try:
            init_db(db)
            eng = open_db(db)
            for i in range(n_robots):
                add_robot(eng, serial=f"L{i:03d}", commissioned="2025-01-01", model="fanuc_lrmate200id7l")
            add_robot(eng, serial="REF", commissioned="2025-01-01", model="fanuc_lrmate200id7l")
            # reference: the same store call without HTTP, one writer
            n_ref = 500
            s = time.perf_counter()
            for k in range(n_ref):
                post_check(eng, "REF", {"time": (dt.datetime(2025, 1, 1) + dt.timedelta(hours=k + 1)).isoformat(),
                                        "hours": k + 1, "trace_mm2": 0.015})
            direct = (time.perf_counter() - s) / n_ref
            port = _port()
            env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "KINREL_FLEET_TOKEN": TOKEN, "PYTHONFAULTHANDLER": "1"}
            log = open(pathlib.Path(folder) / "serve.log", "w+b")  # a file, not a pipe nobody drains
            cmd = [sys.executable, "-m", "kinrel.cli", "serve", "--db", db, "--port", str(port), "--log-level", server_log]
            if keep_alive is not None:
                cmd += ["--keep-alive", str(keep_alive)]
            proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=log)
            url = f"http://127.0.0.1:{port}"
            import httpx

            for _ in range(600):
                try:
                    if httpx.get(url + "/healthz", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            try:
                lat, codes, wall, expected = asyncio.run(_clients(url, n_clients, n_checks, n_robots))
            except Exception:
                log.seek(0)
                print("server log (tail):", log.read()[-3000:].decode(errors="replace"), file=sys.stderr)
                raise
            finally:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=30)
                log.close()
            with eng.connect() as c:
                ids = dict(c.execute(select(schema.robots.c.id, schema.robots.c.serial)).all())
                rows = [(ids[r], h) for r, h in c.execute(select(schema.checks.c.robot_id, schema.checks.c.hours))
                        if ids[r] != "REF"]
            stored = set(rows)
            out = {"backend": backend, "clients": n_clients, "posts": int(lat.size), "codes": codes,
                   "p50_ms": 1e3 * float(np.percentile(lat, 50)), "p99_ms": 1e3 * float(np.percentile(lat, 99)),
                   "max_ms": 1e3 * float(lat.max()), "throughput_per_s": lat.size / wall, "wall_s": wall,
                   "direct_ms": 1e3 * direct, "lost": len(expected - stored), "extra": len(stored - expected),
                   "duplicates": len(rows) - len(stored), "integrity": integrity_check(eng), "load": os.getloadavg()}
            eng.dispose()
            return out
        finally:
            drop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="both", choices=["sqlite", "postgresql", "both"])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--checks", type=int, default=20000)
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--keep-alive", type=float, default=None, metavar="S",
                    help="the server's keep-alive timeout (default: kinrel serve's own)")
    ap.add_argument("--server-log", default="warning", help="kinrel serve --log-level (the log is shown when a run fails)")
    a = ap.parse_args()
    ok = True
    for b in (["sqlite", "postgresql"] if a.backend == "both" else [a.backend]):
        r = run(b, a.clients, a.checks, a.robots, a.keep_alive, a.server_log)
        good = r["codes"].get(201, 0) == r["posts"] == a.checks and r["lost"] == r["extra"] == r["duplicates"] == 0 \
            and r["integrity"] == "ok"
        ok &= good
        print(f"{b:<10} {r['posts']} posts by {r['clients']} clients in {r['wall_s']:.1f} s "
              f"({r['throughput_per_s']:.0f}/s): p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms, max {r['max_ms']:.0f} ms; "
              f"direct store call {r['direct_ms']:.2f} ms (p50 / direct = {r['p50_ms'] / r['direct_ms']:.1f}); "
              f"lost {r['lost']}, extra {r['extra']}, duplicates {r['duplicates']}, integrity {r['integrity']}, "
              f"codes {r['codes']}; load average {' '.join(f'{x:.1f}' for x in r['load'])} -> {'OK' if good else 'FAILED'}",
              flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
