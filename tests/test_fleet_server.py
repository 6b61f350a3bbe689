"""The dashboard and JSON API: a real ``kinrel serve`` on 127.0.0.1 driven with httpx and headless Chromium.

On SQLite and PostgreSQL: pages and JSON read the fleet; posts need the token; bad input gets a
4xx with a JSON reason and stores nothing; a SIGKILL of the server while clients post keeps
exactly the acknowledged writes (plus at most the ones in flight); the same post sent many times
at once is stored once; an idle keep-alive connection outlives the client's own idle timeout.
"""
from __future__ import annotations

import base64
import datetime
import json
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from urllib.parse import quote

import httpx
import numpy as np
import pytest

from test_fleet_store import ROOT, STUDY, counts, db_url  # noqa: F401  (db_url: the both-backends fixture)
from test_report import CHROMIUM, _chromium_or_skip
from test_report import _chromium as chromium_run

TOKEN = "s3cret-token-for-tests"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _populate(db):
    from kinrel.fleet.store import add_robot, init_db, open_db
    from kinrel.fleet.synthetic import load_synthetic_fleet, synthetic_fleet

    init_db(db)
    eng = open_db(db)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        load_synthetic_fleet(eng, synthetic_fleet(4, years=1.5, seed=3), study=STUDY, folder=d)
    add_robot(eng, serial="X<b>&\"1", commissioned="2024-01-01", model="fanuc_lrmate200id7l", cell="<script>alert(1)</script>")
    return eng


class Server:
    def __init__(self, db, tmp_path, max_body=4096, token=TOKEN, extra=()):
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "KINREL_FLEET_TOKEN": token or ""}
        self.log = open(tmp_path / f"server-{self.port}.log", "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "kinrel.cli", "serve", "--db", db, "--port", str(self.port),
                                      "--max-body", str(max_body), *extra], stdout=self.log, stderr=subprocess.STDOUT, env=env)
        deadline = time.time() + 120
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited: {(tmp_path / f'server-{self.port}.log').read_text()}")
            try:
                if httpx.get(self.url + "/healthz", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.3)
        raise AssertionError("server did not answer in 120 s")

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()


@pytest.fixture
def served(db_url, tmp_path):  # noqa: F811
    eng = _populate(db_url)
    srv = Server(db_url, tmp_path)
    yield srv, eng, db_url
    srv.stop()
    eng.dispose()


AUTH = {"Authorization": f"Bearer {TOKEN}"}


def test_pages_and_json_read_the_fleet(served):
    srv, eng, _ = served
    r = httpx.get(srv.url + "/", timeout=120)
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert "default-src 'none'" in r.headers["content-security-policy"]
    page = r.text
    for s in ("SYN-0000", "SYN-0003"):
        assert f'href="/robots/{s}"' in page
    # user strings are escaped: the cell's script tag and the serial's markup appear as text only
    assert "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "X&lt;b&gt;&amp;&quot;1" in page and "<b>" not in page
    fleet = httpx.get(srv.url + "/api/fleet", timeout=120).json()
    assert fleet["n_robots"] == 5
    urg = [(0 if r["alerts"] else 1) for r in fleet["robots"]]
    assert urg == sorted(urg)  # alerts first
    one = httpx.get(srv.url + "/api/robots/SYN-0001", timeout=120).json()
    assert one["status"]["serial"] == "SYN-0001" and len(one["checks"]) == 78
    assert {t["name"] for t in one["forecast"]["targets"]} == {"compact", "medium", "extended"}
    page = httpx.get(srv.url + "/robots/SYN-0001", timeout=120).text
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(imgs) == 3
    for b in imgs:
        assert base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n"
    esc = httpx.get(srv.url + "/robots/" + quote('X<b>&"1', safe=""), timeout=120)
    assert esc.status_code == 200 and "<b>" not in esc.text and "X&lt;b&gt;&amp;&quot;1" in esc.text
    mcf = httpx.get(srv.url + "/api/mcf", timeout=120).json()
    assert mcf["mcf"]["n_systems"] == 4 and mcf["shared_intensity"]["df"] == 6


def test_posts_need_the_token_and_bad_input_is_a_4xx_with_nothing_stored(served):
    srv, eng, _ = served
    url = srv.url + "/api/robots/SYN-0002/checks"
    last = httpx.get(srv.url + "/api/robots/SYN-0002", timeout=120).json()["checks"][-1]
    good = {"time": "2030-01-01T00:00:00", "hours": last["hours"] + 100, "trace_mm2": 0.02}
    before = counts(eng)
    cases = [
        ({}, good, 401, "authorization"),
        ({"Authorization": "Bearer wrong-token-123"}, good, 401, "authorization"),
        ({"Authorization": f"Basic {TOKEN}"}, good, 401, "authorization"),
        (AUTH, {**good, "hours": last["hours"] - 1}, 400, "must increase with time"),
        (AUTH, {**good, "trace_mm2": "lots"}, 400, "trace_mm2: expected a number"),
        (AUTH, {"time": "2030-01-01"}, 400, "missing 'hours'"),
        (AUTH, [good], 422, "JSON object"),
    ]
    for headers, body, code, reason in cases:
        r = httpx.post(url, json=body, headers=headers, timeout=60)
        assert r.status_code == code, (body, r.text)
        assert reason in r.json()["error"], r.text
    r = httpx.post(url, content=b"{not json", headers={**AUTH, "content-type": "application/json"}, timeout=60)
    assert r.status_code == 422 and "not JSON" in r.json()["error"]
    r = httpx.post(srv.url + "/api/robots/NOPE/checks", json=good, headers=AUTH, timeout=60)
    assert r.status_code == 404 and "unknown robot" in r.json()["error"]
    r = httpx.post(url, json={**good, "pad": "x" * 5000}, headers=AUTH, timeout=60)
    assert r.status_code == 413 and "too large" in r.json()["error"]

    def chunks():  # no Content-Length: the limit still holds
        for _ in range(10):
            yield b" " * 1000
    r = httpx.post(url, content=chunks(), headers={**AUTH, "content-type": "application/json"}, timeout=60)
    assert r.status_code == 413
    assert counts(eng) == before
    # the good one, twice: stored once; a contradicting one is a 409
    r = httpx.post(url, json=good, headers=AUTH, timeout=60)
    assert r.status_code == 201 and r.json()["stored"] is True
    r = httpx.post(url, json=good, headers=AUTH, timeout=60)
    assert r.status_code == 200 and r.json()["stored"] is False
    r = httpx.post(url, json={**good, "trace_mm2": 0.03}, headers=AUTH, timeout=60)
    assert r.status_code == 409 and "different check" in r.json()["error"]
    r = httpx.post(srv.url + "/api/robots/SYN-0002/failures", json={"date": "2030-01-02", "hours": good["hours"],
                                                                   "component": "J2 <encoder>", "accuracy": True},
                   headers=AUTH, timeout=60)
    assert r.status_code == 201
    after = counts(eng)
    assert after["checks"] == before["checks"] + 1 and after["failures"] == before["failures"] + 1
    assert "J2 &lt;encoder&gt;" in httpx.get(srv.url + "/robots/SYN-0002", timeout=120).text


def test_the_same_post_sent_at_once_by_many_clients_is_stored_once(served):
    """A client that retries (its answer lost, or while the first try is still in flight) adds nothing."""
    srv, eng, _ = served
    last = httpx.get(srv.url + "/api/robots/SYN-0003", timeout=120).json()["checks"][-1]
    body = {"time": "2031-06-01T12:00:00", "hours": last["hours"] + 50, "trace_mm2": 0.021}
    before = counts(eng)
    n = 8
    gate, answers = threading.Barrier(n), [None] * n

    def post(i):
        with httpx.Client(timeout=120) as c:
            gate.wait(timeout=60)
            r = c.post(srv.url + "/api/robots/SYN-0003/checks", json=body, headers=AUTH)
            answers[i] = (r.status_code, r.json().get("stored"))

    threads = [threading.Thread(target=post, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert sorted(answers) == [(200, False)] * (n - 1) + [(201, True)], answers
    r = httpx.post(srv.url + "/api/robots/SYN-0003/checks", json=body, headers=AUTH, timeout=60)  # a later retry
    assert r.status_code == 200 and r.json()["stored"] is False
    after = counts(eng)
    assert after["checks"] == before["checks"] + 1 and {k: v for k, v in after.items() if k != "checks"} == \
        {k: v for k, v in before.items() if k != "checks"}
    stored = [c for c in httpx.get(srv.url + "/api/robots/SYN-0003", timeout=120).json()["checks"] if c["hours"] == body["hours"]]
    assert len(stored) == 1 and stored[0]["measure"] == pytest.approx(0.021)


def _get(sock) -> int | None:
    """GET /healthz on an open keep-alive connection: the status, or None when the server has closed it."""
    sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    buf = b""
    while b"\r\n\r\n" not in buf:
        part = sock.recv(65536)
        if not part:
            return None
        buf += part
    head, _, body = buf.partition(b"\r\n\r\n")
    assert b"connection: close" not in head.lower()
    size = int(re.search(rb"(?im)^content-length: *(\d+)", head).group(1))
    while len(body) < size:
        part = sock.recv(65536)
        if not part:
            return None
        body += part
    return int(head.split()[1])


def _closed_by_server(sock) -> bool:
    readable, _, _ = select.select([sock], [], [], 0)
    return bool(readable) and sock.recv(1, socket.MSG_PEEK) == b""


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_an_idle_connection_outlives_the_clients_own_idle_timeout(db_url, tmp_path):  # noqa: F811
    """The server must not close a keep-alive connection that a client may still reuse: httpx drops
    a pooled connection after ``keepalive_expiry`` idle seconds; a server closing first races the
    client's next request, which is never read (the client sees a reset). With ``--keep-alive`` the
    server closes an idle connection after that many seconds."""
    from kinrel.fleet.store import init_db

    init_db(db_url)
    client_idle = httpx.Limits().keepalive_expiry  # httpx's default idle expiry of a pooled connection
    assert client_idle is not None and client_idle > 0
    srv = Server(db_url, tmp_path)
    try:
        with socket.create_connection(("127.0.0.1", srv.port), timeout=60) as sock:
            assert _get(sock) == 200
            time.sleep(client_idle + 1.0)
            assert not _closed_by_server(sock)
            assert _get(sock) == 200  # the same connection answers
    finally:
        srv.stop()
    short = Server(db_url, tmp_path, extra=("--keep-alive", "1"))
    try:
        with socket.create_connection(("127.0.0.1", short.port), timeout=60) as sock:
            assert _get(sock) == 200
            time.sleep(0.2)
            assert _get(sock) == 200  # idle 0.2 s < 1 s: kept
            deadline = time.time() + 30
            while not _closed_by_server(sock) and time.time() < deadline:
                time.sleep(0.1)
            assert _closed_by_server(sock)
    finally:
        short.stop()


@pytest.mark.parametrize("value", ["0", "-3", "nan"])
def test_serve_refuses_a_keep_alive_that_is_not_positive(value, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, "-m", "kinrel.cli", "serve", "--db", str(tmp_path / "none.db"), "--keep-alive", value],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--keep-alive: expected seconds" in lines[0], proc.stderr


def test_a_server_without_token_is_read_only(db_url, tmp_path):  # noqa: F811
    eng = _populate(db_url)
    srv = Server(db_url, tmp_path, token=None)
    try:
        r = httpx.post(srv.url + "/api/robots/SYN-0000/checks", json={"time": "2030-01-01", "hours": 1e6, "trace_mm2": 1},
                       headers=AUTH, timeout=60)
        assert r.status_code == 403 and "without a token" in r.json()["error"]
    finally:
        srv.stop()
        eng.dispose()


def test_sigkill_of_the_server_mid_write_keeps_the_acknowledged_writes(db_url, tmp_path):  # noqa: F811
    from sqlalchemy import select

    from kinrel.fleet import schema
    from kinrel.fleet.store import add_robot, init_db, integrity_check, open_db

    init_db(db_url)
    eng = open_db(db_url)
    for i in range(8):
        add_robot(eng, serial=f"W{i}", commissioned="2024-01-01", model="fanuc_lrmate200id7l")
    srv = Server(db_url, tmp_path)
    acked, attempted, lock = set(), set(), threading.Lock()
    stop = threading.Event()
    t0 = datetime.datetime(2024, 1, 1)

    def client(i):
        with httpx.Client(timeout=10) as c:
            for k in range(100000):
                if stop.is_set():
                    return
                key = (f"W{i}", float(k + 1))
                with lock:
                    attempted.add(key)
                try:
                    when = (t0 + datetime.timedelta(minutes=k)).isoformat()
                    r = c.post(f"{srv.url}/api/robots/W{i}/checks", headers=AUTH,
                               json={"time": when, "hours": k + 1, "trace_mm2": 0.015})
                except httpx.HTTPError:
                    return
                if r.status_code == 201:
                    with lock:
                        acked.add(key)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    deadline = time.time() + 60
    while len(acked) < 200 and time.time() < deadline:
        time.sleep(0.05)
    srv.proc.send_signal(signal.SIGKILL)
    srv.proc.wait(timeout=30)
    stop.set()
    for t in threads:
        t.join(timeout=30)
    srv.log.close()
    assert len(acked) >= 200
    assert integrity_check(eng) == "ok"
    with eng.connect() as c:
        ids = dict(c.execute(select(schema.robots.c.id, schema.robots.c.serial)).all())
        stored = {(ids[r], h) for r, h in c.execute(select(schema.checks.c.robot_id, schema.checks.c.hours))}
    assert acked <= stored <= attempted
    assert len(stored - acked) <= 8  # at most one in flight per client
    eng.dispose()


# ----------------------------------------------------------------------------- Chromium
def _chromium(*args, timeout=120):
    return chromium_run(CHROMIUM, *args, timeout=timeout)


_PROBE = ("<script>window.addEventListener('load',function(){var o=[];document.querySelectorAll('img').forEach("
          "function(i){o.push([i.complete,i.naturalWidth,i.naturalHeight])});var p=document.createElement('pre');"
          "p.textContent='PRO'+'BE'+JSON.stringify(o)+'END'+'PROBE';document.body.appendChild(p)});</script>")


@pytest.mark.slow
@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_dashboard_renders_in_headless_chromium(served, tmp_path):
    import matplotlib.image

    exe = _chromium_or_skip()
    assert exe
    srv, _, _ = served
    for path, name in (("/", "fleet"), ("/robots/SYN-0001", "robot")):
        shot = tmp_path / f"{name}.png"
        proc = _chromium(f"--screenshot={shot}", "--window-size=1280,1600", srv.url + path)
        assert shot.exists(), proc.stderr[-2000:]
        console = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln or "Content Security" in ln]
        assert console == [], console  # no console message, no CSP violation
        img = matplotlib.image.imread(shot)
        gray = img[..., :3].mean(axis=-1)
        assert img.shape[:2] == (1600, 1280) and float(gray.var()) > 1e-3 and (gray < 0.3).mean() > 0.003
        keep = os.environ.get("KINREL_FLEET_SCREENSHOTS")
        if keep:
            shutil.copy(shot, os.path.join(keep, f"{name}.png"))
    # every figure decodes in the browser (a copy of the page with a probe script; the served page allows no script)
    page = httpx.get(srv.url + "/robots/SYN-0001", timeout=120).text
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    proc = _chromium("--virtual-time-budget=5000", "--dump-dom", probe.resolve().as_uri())
    m = re.search(r"PROBE(.*?)ENDPROBE", proc.stdout)
    assert m, proc.stderr[-2000:]
    info = json.loads(m.group(1))
    assert len(info) == 3
    for complete, w, h in info:
        assert complete and w > 100 and h > 100
    assert np.all([c for c, _, _ in info])
