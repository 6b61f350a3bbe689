"""The fleet database: schema and migrations, transactional idempotent imports, bad input, kills.

Every test runs on SQLite and on PostgreSQL (the ``db_url`` fixture): the server comes from
``KINREL_TEST_POSTGRES_URL`` (``.ci/start-postgres.sh`` starts one on loopback). In CI a missing
server fails the PostgreSQL tests; elsewhere they skip, saying why. Each PostgreSQL test gets a
fresh database, dropped afterwards.
"""
from __future__ import annotations

import datetime
import os
import pathlib
import signal
import subprocess
import sys
import time
import uuid

import pytest

from kinrel._core.validation import KinrelError

ROOT = pathlib.Path(__file__).resolve().parents[1]
STUDY = ROOT / "examples" / "fleet" / "lrmate_cell.toml"
PG_ENV = "KINREL_TEST_POSTGRES_URL"
BACKENDS = ["sqlite", "postgresql"]


def _pg_base() -> str:
    url = os.environ.get(PG_ENV)
    if url:
        return url
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{PG_ENV} is not set in CI: .ci/run must start PostgreSQL (.ci/start-postgres.sh) before the tests")
    pytest.skip(f"PostgreSQL tests need a server: export {PG_ENV}=\"$(bash .ci/start-postgres.sh)\" (not in CI, so skipped)")


def _fresh_pg() -> tuple[str, callable]:
    from sqlalchemy import create_engine, text

    from kinrel.fleet.store import database_url

    base = database_url(_pg_base())
    name = f"kinrel_t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as c:
            c.execute(text(f'CREATE DATABASE "{name}"'))  # a generated identifier, not user input
    except Exception as exc:  # noqa: BLE001 - any failure to reach the server is reported as such
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"PostgreSQL at {base} is not usable in CI: {exc}")
        pytest.skip(f"PostgreSQL at {base} is not usable ({type(exc).__name__}); not in CI, so skipped")
    url = base.rsplit("/", 1)[0] + "/" + name

    def drop():
        with admin.connect() as c:
            c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()

    return url, drop


@pytest.fixture(params=BACKENDS)
def db_url(request, tmp_path):
    """A URL of an empty database: an SQLite file, or a new PostgreSQL database."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'fleet.db'}"
        return
    url, drop = _fresh_pg()
    try:
        yield url
    finally:
        drop()


@pytest.fixture
def engine(db_url):
    from kinrel.fleet.store import init_db, open_db

    init_db(db_url)
    eng = open_db(db_url)
    yield eng
    eng.dispose()


def write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text, encoding="utf-8")
    return path


def counts(engine) -> dict:
    from sqlalchemy import func, select

    from kinrel.fleet import schema

    with engine.connect() as c:
        return {t.name: c.execute(select(func.count()).select_from(t)).scalar_one()
                for t in (schema.robots, schema.targets, schema.checks, schema.failures, schema.calibrations, schema.imports)}


def add_two(engine):
    from kinrel.fleet.store import add_robot

    add_robot(engine, serial="A1", commissioned="2024-01-01", study=STUDY, cell="c1")
    add_robot(engine, serial="B2", commissioned="2024-02-01", model="fanuc_lrmate200id7l", cell="c2")


CHECKS = """# a comment
serial,time,hours,trace_mm2
A1,2024-01-08,40,0.0150
A1,2024-01-15,80,0.0151
B2,2024-02-08,30,0.0140
A1,2024-01-22,120,0.0153
"""


# ----------------------------------------------------------------------------- schema
def test_migrations_build_the_tables_of_schema_py(engine):
    """Alembic's revision(s) and the SQLAlchemy tables describe the same columns and unique keys."""
    from sqlalchemy import inspect

    from kinrel.fleet import schema

    insp = inspect(engine)
    for t in schema.metadata.sorted_tables:
        cols = {c["name"] for c in insp.get_columns(t.name)}
        assert cols == {c.name for c in t.columns}, t.name
        uniq = {tuple(sorted(u["column_names"])) for u in insp.get_unique_constraints(t.name)}
        uniq |= {tuple(sorted(i["column_names"])) for i in insp.get_indexes(t.name) if i.get("unique")}
        for c in t.constraints:
            if c.__class__.__name__ == "UniqueConstraint":
                assert tuple(sorted(col.name for col in c.columns)) in uniq, (t.name, c.name)


def test_init_is_idempotent_and_open_checks_the_version(db_url, tmp_path):
    from kinrel.fleet.schema import SCHEMA_HEAD
    from kinrel.fleet.store import init_db, open_db, schema_revision

    a = init_db(db_url)
    assert a["revision_before"] is None and a["revision"] == SCHEMA_HEAD
    b = init_db(db_url)
    assert b["revision_before"] == b["revision"] == SCHEMA_HEAD
    assert schema_revision(open_db(db_url)) == SCHEMA_HEAD
    with pytest.raises(KinrelError, match="kinrel fleet init"):
        open_db(str(tmp_path / "nothing.db"))


def test_open_refuses_a_database_without_the_schema(tmp_path):
    import sqlite3

    from kinrel.fleet.store import open_db

    p = tmp_path / "other.db"
    sqlite3.connect(p).execute("CREATE TABLE x (a INTEGER)").connection.commit()
    with pytest.raises(KinrelError, match="not a kinrel fleet database"):
        open_db(str(p))


def test_database_url_forms():
    from kinrel.fleet.store import database_url

    assert database_url("fleet.db") == "sqlite:///fleet.db"
    assert database_url("postgresql://u@h/db") == "postgresql+psycopg://u@h/db"
    assert database_url("sqlite:///x.db") == "sqlite:///x.db"
    with pytest.raises(KinrelError, match="db:"):
        database_url("mysql://x")


# ----------------------------------------------------------------------------- robots
def test_add_robot_and_duplicate_serial(engine):
    from kinrel.fleet.store import Conflict, add_robot

    r = add_robot(engine, serial="A1", commissioned="2024-01-01", study=STUDY, cell="c1")
    assert r["model_kind"] == "study" and r["targets"] == ["compact", "medium", "extended"]
    before = counts(engine)
    with pytest.raises(Conflict, match="already in the fleet"):
        add_robot(engine, serial="A1", commissioned="2024-01-01", model="fanuc_lrmate200id7l")
    with pytest.raises(KinrelError, match="robot"):
        add_robot(engine, serial="Z9", commissioned="2024-01-01", model="no_such_robot")
    with pytest.raises(KinrelError, match="without '/'"):
        add_robot(engine, serial="A/1", commissioned="2024-01-01", model="fanuc_lrmate200id7l")
    with pytest.raises(KinrelError, match="commissioned"):
        add_robot(engine, serial="Z9", commissioned="yesterday", model="fanuc_lrmate200id7l")
    assert counts(engine) == before


# ----------------------------------------------------------------------------- imports
def test_import_is_idempotent(engine, tmp_path):
    from kinrel.fleet.store import import_checks

    add_two(engine)
    f = write(tmp_path / "c.csv", CHECKS)
    a = import_checks(engine, f)
    assert (a.added, a.skipped, a.already_imported) == (4, 0, False)
    b = import_checks(engine, f)
    assert b.already_imported and b.added == 0
    # a different file repeating two rows and adding one: the repeats are skipped
    g = write(tmp_path / "d.csv", "serial,time,hours,trace_mm2\nA1,2024-01-15,80,0.0151\nA1,2024-01-22,120,0.0153\n"
                                  "A1,2024-01-29,160,0.0154\n")
    c = import_checks(engine, g)
    assert (c.added, c.skipped) == (1, 2)
    assert counts(engine)["checks"] == 5 and counts(engine)["imports"] == 2


def test_sigma_per_axis_is_stored_as_the_trace(engine, tmp_path):
    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import import_checks

    add_two(engine)
    import_checks(engine, write(tmp_path / "s.csv", "time,hours,sigma_x_mm,sigma_y_mm,sigma_z_mm,ap_mm\n"
                                                     "2024-01-08T10:00:00+02:00,40,0.05,0.06,0.07,0.3\n"), serial="A1")
    (row,) = load_fleet(engine).robot("A1").checks
    assert row["measure"] == pytest.approx(0.05**2 + 0.06**2 + 0.07**2, rel=1e-12)
    assert row["measure_kind"] == "trace" and row["ap_mm"] == 0.3
    assert row["time"] == "2024-01-08T08:00:00"  # UTC


@pytest.mark.parametrize("bad, match", [
    ("A1,2024-01-29,160,abc\n", "line 7: trace_mm2: expected a number"),
    ("A1,2024-01-29,160\n", "line 7: expected 4 fields"),
    ("A1,29/01/2024,160,0.0154\n", "line 7: time: expected an ISO 8601"),
    ("ZZ,2024-01-29,160,0.0154\n", "line 7: unknown robot 'ZZ'"),
    ("A1,2024-01-29,100,0.0154\n", "line 7: robot 'A1': operating hours must increase with time"),
    ("A1,2024-01-29,80,0.0199\n", "line 7: robot 'A1' already has a different check at 80 h"),
    ("A1,2024-01-29,-5,0.0154\n", "line 7: hours: expected a finite number >= 0"),
    ("A1,2024-01-29,160,0\n", "line 7: trace_mm2: expected a finite number > 0"),
])
def test_a_bad_row_rejects_the_whole_file(engine, tmp_path, bad, match):
    from kinrel.fleet.store import import_checks

    add_two(engine)
    before = counts(engine)
    with pytest.raises(KinrelError, match=match):
        import_checks(engine, write(tmp_path / "bad.csv", CHECKS + bad))
    assert counts(engine) == before  # nothing of the file, not even its first good rows


def test_hours_against_stored_checks_and_mixed_measures(engine, tmp_path):
    from kinrel.fleet.store import import_checks, post_check

    add_two(engine)
    import_checks(engine, write(tmp_path / "c.csv", CHECKS))
    before = counts(engine)
    with pytest.raises(KinrelError, match="must increase with time"):
        post_check(engine, "A1", {"time": "2024-01-30", "hours": 100, "trace_mm2": 0.016})
    with pytest.raises(KinrelError, match="mix measures"):
        post_check(engine, "A1", {"time": "2024-02-05", "hours": 200, "rp_mm": 0.1})
    assert counts(engine) == before
    assert post_check(engine, "A1", {"time": "2024-02-05", "hours": 200, "trace_mm2": 0.0155})["stored"]
    assert not post_check(engine, "A1", {"time": "2024-02-05", "hours": 200, "trace_mm2": 0.0155})["stored"]


def test_failures_import(engine, tmp_path):
    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import import_failures

    add_two(engine)
    f = write(tmp_path / "f.csv", "serial,date,hours,component,accuracy,type\nA1,2024-03-01,300,J2 encoder,yes,failure\n"
                                  "A1,2024-04-01,600,,no,censored\nB2,2024-03-05,200,fan,no,failure\n")
    r = import_failures(engine, f)
    assert (r.added, r.rows) == (2, 2)
    assert import_failures(engine, f).already_imported
    a1 = load_fleet(engine).robot("A1")
    assert [(x["hours"], x["component"], bool(x["accuracy"])) for x in a1.failures] == [(300.0, "J2 encoder", True)]
    with pytest.raises(KinrelError, match="line 2: accuracy: expected yes/no"):
        import_failures(engine, write(tmp_path / "g.csv", "serial,date,hours,accuracy\nA1,2024-03-01,300,maybe\n"))


def test_calibrations(engine):
    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import Conflict, add_calibration

    add_two(engine)
    add_calibration(engine, "A1", hours=500, date="2024-03-01", gamma=0.85)
    with pytest.raises(Conflict):
        add_calibration(engine, "A1", hours=500, date="2024-03-02")
    with pytest.raises(KinrelError, match="gamma"):
        add_calibration(engine, "A1", hours=600, date="2024-03-02", gamma=1.5)
    with pytest.raises(KinrelError, match="unknown robot"):
        add_calibration(engine, "nope", hours=600, date="2024-03-02")
    assert [c["hours"] for c in load_fleet(engine).robot("A1").calibrations] == [500.0]


def test_import_robots_and_calibrations_are_transactional_and_idempotent(engine, tmp_path):
    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import Conflict, add_robot, import_calibrations, import_robots

    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "cell.toml").write_text(STUDY.read_text(), encoding="utf-8")
    robots = write(tmp_path / "robots.csv", "# fleet\nserial,cell,commissioned,study,model\n"
                   "R1,c1,2024-01-01,studies/cell.toml,\n"      # relative to the file's folder
                   "R2,c1,2024-01-02,,fanuc_lrmate200id7l\n"
                   "R3,c2,2024-01-03,,\n")                       # takes the argument
    r = import_robots(engine, robots, study=STUDY)
    assert (r.added, r.skipped, r.already_imported) == (3, 0, False)
    fleet = load_fleet(engine)
    kinds = {x.serial: x.model_kind for x in fleet.robots}
    assert kinds == {"R1": "study", "R2": "catalogue", "R3": "study"}
    before = counts(engine)
    assert before["targets"] == 6  # the study's three targets, twice
    assert import_robots(engine, robots, study=STUDY).already_imported and counts(engine) == before
    # the same robots in another file (a new row and two present ones): only the new one is added
    more = write(tmp_path / "more.csv", "serial,cell,commissioned,model\nR2,c1,2024-01-02,fanuc_lrmate200id7l\n"
                 "R4,c3,2024-02-01,fanuc_lrmate200id7l\n")
    r = import_robots(engine, more)
    assert (r.added, r.skipped) == (1, 1)
    # a present serial with other data, a duplicate serial in a file, a bad row: the file is refused whole
    for text, exc, match in [
        ("serial,cell,commissioned,model\nR9,c,2024-01-01,fanuc_lrmate200id7l\nR2,other,2024-01-02,fanuc_lrmate200id7l\n",
         Conflict, "line 3: robot 'R2' is already in the fleet with a different cell"),
        ("serial,commissioned,model\nR9,2024-01-01,fanuc_lrmate200id7l\nR9,2024-01-01,fanuc_lrmate200id7l\n",
         Conflict, "line 3: serial 'R9' is already on line 2"),
        ("serial,commissioned,model\nR9,2024-01-01,fanuc_lrmate200id7l\nR8,yesterday,fanuc_lrmate200id7l\n",
         KinrelError, "line 3: commissioned"),
        ("serial,commissioned,model\nR9,2024-01-01,no_such_robot\n", KinrelError, "line 2: .*robot"),
        ("serial,commissioned\nR9,2024-01-01\n", KinrelError, "line 2: model/study"),
        ("serial,cell\nR9,c\n", KinrelError, "line 2: expected a 'commissioned' date"),
        ("name,commissioned\nR9,2024-01-01\n", KinrelError, r"line 1: expected a 'serial' column, got name"),
    ]:
        n = counts(engine)
        with pytest.raises(exc, match=match):
            import_robots(engine, write(tmp_path / "bad.csv", text))
        assert counts(engine) == n
    with pytest.raises(Conflict):  # add_robot keeps refusing a present serial
        add_robot(engine, serial="R4", commissioned="2024-02-01", model="fanuc_lrmate200id7l")
    # calibrations: one transaction; the same rows again are present, a contradicting one is refused
    cals = write(tmp_path / "cal.csv", "serial,hours,date,gamma\nR1,500,2024-03-01,0.85\nR2,700,2024-03-05,\n")
    r = import_calibrations(engine, cals)
    assert (r.added, r.skipped) == (2, 0) and import_calibrations(engine, cals).already_imported
    again = write(tmp_path / "cal2.csv", "serial,hours,date,gamma\nR1,500,2024-03-01,0.85\nR3,900,2024-04-01,\n")
    r = import_calibrations(engine, again)
    assert (r.added, r.skipped) == (1, 1)  # R3 new, R1's identical row present
    n = counts(engine)
    for text, match in [("serial,hours,date\nR4,100,2024-05-01\nR1,500,2024-03-09\n", "line 3: robot 'R1' already has a calibration"),
                        ("serial,hours,date,gamma\nR4,100,2024-05-01,1.5\n", "line 2: gamma"),
                        ("serial,hours,date,reset\nR4,100,2024-05-01,some\n", "line 2: reset"),
                        ("serial,hours,date\nNOPE,100,2024-05-01\n", "unknown robot 'NOPE'")]:
        with pytest.raises(KinrelError, match=match):
            import_calibrations(engine, write(tmp_path / "badcal.csv", text))
        assert counts(engine) == n
    cal = {x.serial: [c["hours"] for c in x.calibrations] for x in load_fleet(engine).robots}
    assert cal == {"R1": [500.0], "R2": [700.0], "R3": [900.0], "R4": []}


# ----------------------------------------------------------------------------- kill mid-import
_KILL_SCRIPT = """
import sys
from kinrel.fleet.store import open_db, import_checks
eng = open_db(sys.argv[1])
for f in sys.argv[2:]:
    import_checks(eng, f)
    print("done", f, flush=True)
"""


def test_sigkill_mid_import_keeps_exactly_the_committed_files(db_url, tmp_path):
    """Import 6 files of 4000 rows in turn, SIGKILL the process while it works: every file is
    either wholly present (with its imports row) or absent, and the database checks out."""
    from sqlalchemy import select

    from kinrel.fleet import schema
    from kinrel.fleet.store import add_robot, init_db, integrity_check, open_db

    init_db(db_url)
    eng = open_db(db_url)
    for i in range(6):
        add_robot(eng, serial=f"K{i}", commissioned="2024-01-01", model="fanuc_lrmate200id7l")
    files = []
    for i in range(6):
        t0 = datetime.datetime(2020, 1, 1)
        rows = "".join(f"K{i},{(t0 + datetime.timedelta(hours=h)).isoformat()},{h},0.015\n" for h in range(4000))
        files.append(str(write(tmp_path / f"k{i}.csv", "serial,time,hours,trace_mm2\n" + rows)))
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, db_url, *files], stdout=subprocess.PIPE, text=True, env=env)
    first = proc.stdout.readline()  # the first file committed
    assert first.startswith("done"), first
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    done = [first.split()[1]] + [ln.split()[1] for ln in proc.stdout.read().splitlines() if ln.startswith("done")]
    assert integrity_check(eng) == "ok"
    with eng.connect() as c:
        imported = {r.filename: r.rows for r in c.execute(select(schema.imports.c.filename, schema.imports.c.rows))}
        per_robot = dict(c.execute(select(schema.robots.c.serial, schema.robots.c.id)).all())
        n = {s: c.execute(select(schema.checks.c.id).where(schema.checks.c.robot_id == rid)).all() for s, rid in per_robot.items()}
    assert set(done) <= set(imported) and len(imported) <= len(done) + 1  # the one in flight may have committed unseen
    for i, f in enumerate(files):
        assert len(n[f"K{i}"]) == (4000 if f in imported else 0), f
        if f in imported:
            assert imported[f] == 4000
    eng.dispose()


def test_iso9283_file_becomes_one_check(engine, tmp_path):
    """Cycles x = 101, 99, 100, 100 / y = 200, 200, 202, 198 / z = 300, 300, 300.5, 299.5 mm: by hand
    σ_x = sqrt(2/3), σ_y = sqrt(8/3), σ_z = sqrt(1/6) (n - 1), and RP_l below."""
    import math

    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import import_iso9283

    add_two(engine)
    f = write(tmp_path / "m.csv", "pose_id,x,y,z\nP1,101,200,300\nP1,99,200,300\nP1,100,202,300.5\nP1,100,198,299.5\n")
    r = import_iso9283(engine, f, serial="A1", time="2024-02-01", hours=400)
    assert r.added == 1
    assert import_iso9283(engine, f, serial="A1", time="2024-02-01", hours=400).already_imported
    (row,) = load_fleet(engine).robot("A1").checks
    assert row["sigma_x_mm"] == pytest.approx(math.sqrt(2 / 3), rel=1e-9)
    assert row["sigma_y_mm"] == pytest.approx(math.sqrt(8 / 3), rel=1e-9)
    assert row["sigma_z_mm"] == pytest.approx(math.sqrt(1 / 6), rel=1e-9)
    assert row["measure"] == pytest.approx(2 / 3 + 8 / 3 + 1 / 6, rel=1e-9)
    # RP_l = mean(l) + 3 s(l), l_j = |P_j - P̄|, P̄ = (100, 200, 300)
    l = [1.0, 1.0, math.hypot(2, 0.5), math.hypot(2, 0.5)]
    mean = sum(l) / 4
    s = math.sqrt(sum((x - mean) ** 2 for x in l) / 3)
    assert row["rp_mm"] == pytest.approx(mean + 3 * s, rel=1e-9)
